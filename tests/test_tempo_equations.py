"""Eqs. (4)-(7) of the paper against hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from egospeedup import tempo as eq


def test_phase_lengths_eq3():
    b = np.array([[0, 4, 10, 12], [0, 1, 2, 7]])
    np.testing.assert_array_equal(eq.phase_lengths(b), [[4, 6, 2], [1, 1, 5]])


def test_pairwise_ratio_eq4():
    lr = np.array([[10, 6]])  # E=1, P=2
    lh = np.array([[5, 3], [2, 6]])  # M=2
    r = eq.pairwise_ratios(lr, lh)
    assert r.shape == (1, 2, 2)
    np.testing.assert_allclose(r[0], [[2.0, 2.0], [5.0, 1.0]])


def test_mean_of_ratios_is_not_ratio_of_means():
    # robot phase of 12 steps, human references of 2 and 6 steps:
    # ratios 6 and 2 -> mean 4; the ratio of mean lengths would be 12 / 4 = 3.
    v, r_bar = eq.target_tempo([[12]], [[2], [6]])
    assert r_bar[0, 0] == pytest.approx(4.0)
    assert v[0, 0] == pytest.approx(4.0)
    assert r_bar[0, 0] != pytest.approx(12 / np.mean([2, 6]))  # not the ratio of mean lengths


def test_median_aggregation():
    v, r_bar = eq.target_tempo([[12]], [[2], [4], [6]], agg="median")
    # ratios 6, 3, 2 -> median 3 (mean would be 11/3)
    assert r_bar[0, 0] == pytest.approx(3.0)
    assert v[0, 0] == pytest.approx(3.0)


def test_clamp_at_one_eq5():
    v, r_bar = eq.target_tempo([[4, 20]], [[8, 10], [8, 10]])
    np.testing.assert_allclose(r_bar, [[0.5, 2.0]])
    np.testing.assert_allclose(v, [[1.0, 2.0]])


def test_time_scale_seconds():
    # robot 10 Hz, human 20 Hz: 10 robot steps = 1 s, 10 human steps = 0.5 s -> 2x in seconds
    v, _ = eq.target_tempo([[10]], [[10]], time_scale=20 / 10)
    assert v[0, 0] == pytest.approx(2.0)


def test_global_tempo_ablation():
    v, ratio = eq.global_tempo([40, 10], [10, 30])
    # mean human total 20: 40/20 = 2, 10/20 = 0.5 -> clamped to 1
    np.testing.assert_allclose(ratio, [2.0, 0.5])
    np.testing.assert_allclose(v, [2.0, 1.0])


def test_unknown_aggregate():
    with pytest.raises(ValueError, match="mean"):
        eq.aggregate_ratios(np.ones((1, 1, 1)), "mode")  # type: ignore[arg-type]


def test_window_tempo_eq6():
    b = [0, 2, 5]
    np.testing.assert_array_equal(eq.phase_of_step(b), [0, 0, 1, 1, 1])
    np.testing.assert_allclose(eq.step_tempo(b, [2.0, 3.0]), [2, 2, 3, 3, 3])
