"""Open/close decoding of a continuous gripper command, with hysteresis."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from egospeedup.errors import UsageError


@dataclass(frozen=True)
class GripperDecoder:
    """Open/close decoding of a continuous gripper command with hysteresis.

    The command at action index ``index`` becomes ``closed_value`` once it rises above
    ``close_above`` and ``open_value`` once it falls below ``open_below``; in between the
    previous state is kept, so a command hovering near the middle cannot make the fingers
    flip open and shut at every re-plan. Demonstrations that command only 0 (open) and 1
    (closed) keep every demonstrated action.
    """

    index: int = -1
    close_above: float = 0.6
    open_below: float = 0.4
    open_value: float = 0.0
    closed_value: float = 1.0

    def __post_init__(self) -> None:
        if not self.open_below <= self.close_above:
            raise UsageError(
                f"gripper hysteresis needs open_below <= close_above, got {self.open_below} "
                f"and {self.close_above}"
            )

    def decode(self, action: np.ndarray, closed: bool) -> tuple[np.ndarray, bool]:
        """``(action with its gripper command decoded, the new closed state)``; the input
        is not modified."""
        a = action.copy()
        v = float(a[self.index])
        if v > self.close_above:
            closed = True
        elif v < self.open_below:
            closed = False
        a[self.index] = self.closed_value if closed else self.open_value
        return a, closed
