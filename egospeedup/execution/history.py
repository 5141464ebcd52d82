"""The observation history a policy conditions on, when it runs faster than it was trained.

At execution tempo ``v`` one control period is ``v`` of the policy's own (training) steps,
so the last observations, one period apart, are ``v`` of its steps apart; a policy that
conditions on more than one observation sees its history stretched. :data:`HISTORIES`
names the three ways to give it one.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

HISTORIES: tuple[str, ...] = ("recorded", "interpolated", "substep")
"""The observation history at an execution tempo ``v``.

- ``recorded``: the last observations as they came, one control period apart, i.e. ``v``
  of the policy's own steps apart (what a plain faster execution gives the policy).
- ``interpolated``: back-interpolated to one of the policy's own steps,
  ``o(t - k/v) = (1 - f) o[t - i] + f o[t - i - 1]`` with ``i = floor(k/v)``,
  ``f = k/v - i`` (in control periods); for two observations ``o(t) + (o(t-1) - o(t)) / v``.
- ``substep``: the state ``ctrl_dt / v`` before the current observation, observed there
  (a simulation below the control period has it; a real robot has it for proprioception
  logged at a high rate, not for a camera at the control rate).
"""


def interpolated_history(history: ArrayLike, tempo: float, steps: int) -> NDArray:
    """The observation history at the policy's own spacing, from observations ``v`` apart.

    ``history`` holds the last observations one control period apart, newest last; at
    tempo ``v`` a control period is ``v`` of the policy's own steps, so the observation
    ``k`` of its steps back lies ``k / v`` periods back:
    ``h_k = (1 - f) o[-1 - i] + f o[-2 - i]``, ``i = floor(k / v)``, ``f = k / v - i``
    (the oldest observation where ``i`` runs past the history).

    Args:
        history: (N, D) observations, newest last (N >= 1).
        tempo: v >= 1.
        steps: S, the observations the policy conditions on.

    Returns:
        (S, D) history, oldest first, in ``history``'s dtype; ``history[-S:]`` at v = 1.
    """
    h = np.asarray(history)
    n = h.shape[0]
    out = np.empty((steps, *h.shape[1:]), dtype=h.dtype)
    for k in range(steps):  # k of the policy's steps back; out[S-1-k]
        u = k / tempo
        i = math.floor(u + 1e-12)
        f = u - i
        a = h[max(n - 1 - i, 0)]
        if f <= 1e-12:
            out[steps - 1 - k] = a
        else:
            b = h[max(n - 2 - i, 0)]
            out[steps - 1 - k] = (1 - f) * a + f * b
    return out
