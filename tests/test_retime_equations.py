"""Eq. (2): retimed action chunks; hand cases, properties and a peer cross-check."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from egospeedup.retime import interpolate_actions, retime_chunks, retime_indices


def test_indices_hand_case():
    idx = retime_indices([1.5, 2.0], horizon=3)
    np.testing.assert_allclose(idx, [[0.5, 2.0, 3.5], [2.0, 4.0, 6.0]])


def test_chunks_hand_case_with_interpolation_and_pad():
    a = np.arange(6, dtype=np.float64)[:, None] * np.array([[1.0, 10.0]])  # (6, 2)
    chunks, pad = retime_chunks(a, np.full(6, 1.5), horizon=3)
    assert chunks.shape == (6, 3, 2) and pad.shape == (6, 3)
    np.testing.assert_allclose(chunks[0, :, 0], [0.5, 2.0, 3.5])
    np.testing.assert_allclose(chunks[0, :, 1], [5.0, 20.0, 35.0])
    # t = 4: indices 4.5, 6.0, 7.5 -> 4.5, then clamped to the last action (5)
    np.testing.assert_allclose(chunks[4, :, 0], [4.5, 5.0, 5.0])
    np.testing.assert_array_equal(pad[4], [False, True, True])
    np.testing.assert_array_equal(pad[0], [False, False, False])


def test_index_exactly_last_is_not_pad():
    _, pad = retime_chunks(np.zeros((4, 1)), np.full(4, 1.0), horizon=1)
    assert not pad.any()


def test_dtype_preserved():
    chunks, _ = retime_chunks(np.ones((5, 3), dtype=np.float32), 1.3, 4)
    assert chunks.dtype == np.float32


def strided_reference(a: np.ndarray, factor: int, horizon: int) -> np.ndarray:
    """DemoSpeedup-style strided targets: a[t + k(j+1) - 1], last action past the end.

    At 2x: a[t+1], a[t+3], ...; at 4x: a[t+3], a[t+7], ... Written as a plain loop,
    independently of the vectorised code under test.
    """
    T = len(a)
    out = np.empty((T, horizon, a.shape[1]), dtype=a.dtype)
    for t in range(T):
        for j in range(horizon):
            out[t, j] = a[min(t + factor * (j + 1) - 1, T - 1)]
    return out


def test_integer_factors_match_demospeedup_strided_targets():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(57, 7))
    for k in (1, 2, 3, 4):
        chunks, _ = retime_chunks(a, float(k), horizon=16)
        np.testing.assert_array_equal(chunks, strided_reference(a, k, 16))
    chunks, _ = retime_chunks(a, 2.0, 16)
    np.testing.assert_array_equal(chunks[0, :3], a[[1, 3, 5]])
    chunks, _ = retime_chunks(a, 4.0, 16)
    np.testing.assert_array_equal(chunks[0, :3], a[[3, 7, 11]])


@settings(max_examples=60, deadline=None)
@given(
    T=st.integers(1, 40),
    A=st.integers(1, 4),
    H=st.integers(1, 20),
    seed=st.integers(0, 2**31 - 1),
)
def test_tempo_one_reproduces_original_chunks(T, A, H, seed):
    a = np.random.default_rng(seed).normal(size=(T, A))
    chunks, pad = retime_chunks(a, 1.0, H)
    for t in range(T):
        for j in range(H):
            np.testing.assert_array_equal(chunks[t, j], a[min(t + j, T - 1)])
            assert pad[t, j] == (t + j > T - 1)


@settings(max_examples=60, deadline=None)
@given(
    T=st.integers(2, 40),
    H=st.integers(1, 16),
    v1=st.floats(1.0, 6.0),
    dv=st.floats(0.0, 3.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_chunks_monotone_in_tempo_for_monotone_actions(T, H, v1, dv, seed):
    rng = np.random.default_rng(seed)
    a = np.cumsum(rng.uniform(0, 1, size=(T, 3)), axis=0)  # non-decreasing actions
    lo, _ = retime_chunks(a, v1, H)
    hi, _ = retime_chunks(a, v1 + dv, H)
    assert np.all(hi >= lo - 1e-9)


def test_interpolate_scalar_indices():
    a = np.array([[0.0], [2.0], [4.0]])
    vals, pad = interpolate_actions(a, np.array([0.25, 1.5, 2.0, 9.0]))
    np.testing.assert_allclose(vals[:, 0], [0.5, 3.0, 4.0, 4.0])
    np.testing.assert_array_equal(pad, [False, False, False, True])
