"""A chunk policy executed at a tempo, for any policy and any control loop.

The paper's retiming (Eq. 2) applied at execution time: a policy trained at the
demonstrations' pace predicts its chunk as always, and the chunk is executed ``v`` times
faster, ``v`` the tempo of the current phase (a number, a tempo table from
``egospeedup tempo``, or a callable). NumPy only: importing this package loads neither
torch nor MuJoCo.

- :mod:`~egospeedup.execution.tempo`: the tempo (:class:`ExecTempo`, tempo tables);
- :mod:`~egospeedup.execution.chunk`: Eq. (2) on a chunk, entries per plan;
- :mod:`~egospeedup.execution.rotations`: rotation components on SO(3);
- :mod:`~egospeedup.execution.history`: the observation history at a tempo;
- :mod:`~egospeedup.execution.limits`: the limit-aware tempo (each chunk as fast as the
  arm's joint limits allow);
- :mod:`~egospeedup.execution.phases`: the phase schema and its online tracker;
- :mod:`~egospeedup.execution.gripper`: the gripper command's decoding;
- :mod:`~egospeedup.execution.executor`: :class:`Executor`, the one object a control
  loop calls once per control period.

docs/own-loop.md shows it in a loop of one's own.
"""

from egospeedup.execution.chunk import entries_per_plan, exec_chunk, exec_indices
from egospeedup.execution.executor import ChunkFn, Executor, as_exec_tempo
from egospeedup.execution.gripper import GripperDecoder
from egospeedup.execution.history import HISTORIES, interpolated_history
from egospeedup.execution.limits import JointLimits, limit_walk, plan_disagreement
from egospeedup.execution.phases import EVENTS, FOUR_PHASE_EVENTS, PhaseSchema, PhaseTracker
from egospeedup.execution.rotations import RotationSlice, slerp
from egospeedup.execution.tempo import ExecTempo, parse_exec_tempo, read_phase_tempi, table_task

__all__ = [
    "EVENTS",
    "FOUR_PHASE_EVENTS",
    "HISTORIES",
    "ChunkFn",
    "ExecTempo",
    "Executor",
    "GripperDecoder",
    "JointLimits",
    "PhaseSchema",
    "PhaseTracker",
    "RotationSlice",
    "as_exec_tempo",
    "entries_per_plan",
    "exec_chunk",
    "exec_indices",
    "interpolated_history",
    "limit_walk",
    "parse_exec_tempo",
    "plan_disagreement",
    "read_phase_tempi",
    "slerp",
    "table_task",
]
