"""What every simulated task is: the :class:`Task` interface, and the shared pieces.

A task is one module of this package (``block.py``, ``rope.py``) holding everything
about it: its scene objects, how its configurations are sampled and applied, its
observations, the waypoints its demonstrators follow and their pace
(:class:`OperatorTiming`, :class:`HumanTiming`), its phase names, its success and
failure checks with their failure kinds, its grasp target and its time limit. The rest
of the tool reads a task only through this interface (``egospeedup.sim.tasks.get``).

Success and failure are read from the simulator state only (object poses, finger
contacts); nothing here knows which method produced the motion.

Importing this package loads numpy only: MuJoCo is imported where a scene is built or
read, so the light commands (``tempo``, ``retime``, ``segment``) can ask a task's phase
names without it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import mujoco


ARM_FAILURES: tuple[str, ...] = ("protective_stop", "sim_unstable")
"""The failures every task can end in, beside its own (:attr:`Task.failure_kinds`): the
arm's safety system stopped it (a joint or the TCP too fast), or the simulation left
physics (:class:`egospeedup.sim.env.ArmStop`)."""


@dataclass(frozen=True)
class Waypoint:
    """A TCP target of a plan: position (3,), yaw, gripper command, and the move's kind.

    ``kind`` describes the movement for the demonstrators' timing models: ``free``
    (travel), ``precise`` (a short move to a tight target), ``carry`` (with a load),
    ``grip`` (gripper change only), with ``width`` the target tolerance in metres
    (Fitts' W) and ``phase`` the phase the move belongs to.
    """

    pos: tuple[float, float, float]
    yaw: float
    grip: float
    kind: str
    width: float
    phase: int


@dataclass(frozen=True)
class OperatorTiming:
    """Pace of the simulated teleoperator on one task (seconds, metres per second).

    Attributes:
        speed: TCP cruise speed range per kind of move (``free``, ``carry``, ``precise``).
        hesitate_p: probability of a hesitation before a precise move or a gripper action.
        hesitate: its duration range.
        close_wait: the confirmation wait after commanding the gripper closed (on top of
            ``GRIPPER_SETTLE``), before the operator moves on.
        open_wait: the wait after commanding the gripper open (on top of ``GRIPPER_SETTLE``).
        final_hold: how long the operator holds still at the end.
        phase_speed: a factor on ``speed`` per phase of the move (approach, grasp,
            manipulation, release).
    """

    speed: dict[str, tuple[float, float]]
    hesitate_p: float
    hesitate: tuple[float, float]
    close_wait: tuple[float, float]
    open_wait: tuple[float, float]
    final_hold: float
    phase_speed: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class HumanTiming:
    """Timing model of the human demonstrator on one task.

    Every move is minimum-jerk with the Fitts' law duration ``a + b log2(D / W + 1)``
    (``a`` s, ``b`` s/bit), per phase of the move; a move that carries a load is also kept
    under the peak acceleration ``carry_accel`` (m/s^2); a gripper action takes the
    fingers' travel time plus ``grip_reaction`` s; the demonstrator holds still
    ``final_hold`` s at the end.
    """

    fitts_a: tuple[float, float, float, float]
    fitts_b: tuple[float, float, float, float]
    carry_accel: float
    grip_reaction: tuple[float, float]
    final_hold: float

    def fitts_time(self, distance: float, width: float, phase: int) -> float:
        """Fitts' law movement time (s), Shannon form, with this phase's constants."""
        return self.fitts_a[phase] + self.fitts_b[phase] * np.log2(
            distance / max(width, 1e-4) + 1.0
        )


class Monitor(Protocol):
    """Follows one episode step by step (:meth:`update` after every control step) and
    classifies it at the end."""

    def update(self) -> None: ...

    def success(self) -> bool: ...

    def outcome(self) -> tuple[bool, str | None]:
        """(success, failure kind or None); the kind is one of the task's ``failure_kinds``."""
        ...


class Task(ABC):
    """One simulated task: its class attributes describe it, its methods build and read
    its scene. One instance serves one simulation (:meth:`bind` stores the model's ids).

    Class attributes:
        name: the task's name (``--task``), its module's name.
        phase_names: its ordered phases, as in the paper (Sec. V-A): the phase schema every
            demonstration, tempo table, plot and report of the task uses.
        phase_starts: the event that starts each phase (``start`` for the first, then
            ``close``, ``motion``, ``open`` or ``external``: the rules of ``segment``),
            which the online phase tracker follows (:class:`egospeedup.execution.PhaseSchema`).
        failure_kinds: every failure :meth:`Monitor.outcome` can report, in table order
            (a trial can also end in one of :data:`ARM_FAILURES`).
        grasp_failure: the failure kind meaning the object never followed the gripper.
        grasp_target_key: the observation that is the grasp target minus the TCP position
            (m), which the grasp timing of ``eval`` reads.
        time_limit: seconds an episode may run before it counts as failed.
        operator: the teleoperator's pace on it (the robot demonstrations).
        human: the human demonstrator's timing on it.
        paper_nominal_time: the paper's Nominal mean successful time (s, Table I) the
            operator's pace is set to.
        paper_tempo: the paper's phase tempo profile (Sec. V) the human model is set to.
        bundled_demos: (robot, human) demonstrations of its bundled data set
            (``data/<name>/``, ``make data``).
    """

    name: ClassVar[str]
    phase_names: ClassVar[tuple[str, ...]]
    phase_starts: ClassVar[tuple[str, ...]] = ("start", "close", "motion", "open")
    failure_kinds: ClassVar[tuple[str, ...]]
    grasp_failure: ClassVar[str]
    grasp_target_key: ClassVar[str]
    time_limit: ClassVar[float] = 40.0
    operator: ClassVar[OperatorTiming]
    human: ClassVar[HumanTiming]
    paper_nominal_time: ClassVar[float]
    paper_tempo: ClassVar[tuple[float, ...]]
    bundled_demos: ClassVar[tuple[int, int]] = (80, 40)

    @abstractmethod
    def add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the task's bodies to the scene (the arm, table and hand are there)."""

    @abstractmethod
    def bind(self, model: mujoco.MjModel) -> None:
        """Look up the ids the other methods use in the compiled ``model``."""

    @abstractmethod
    def sample_config(self, rng: np.random.Generator) -> dict:
        """One configuration (JSON-able): object poses and the TCP's start (``tcp_start``)."""

    @abstractmethod
    def apply_config(self, model: mujoco.MjModel, data: mujoco.MjData, config: dict) -> None:
        """Place the objects as ``config`` says."""

    @abstractmethod
    def object_obs(self, data: mujoco.MjData) -> dict[str, NDArray]:
        """The objects' observations in the world frame (name -> 1-D array)."""

    @abstractmethod
    def relative_obs(self, data: mujoco.MjData, tcp: NDArray, tcp_yaw: float) -> dict[str, NDArray]:
        """The task relative to the gripper (name -> 1-D array); holds ``grasp_target_key``."""

    @abstractmethod
    def motion_key(self) -> str:
        """The object observation whose motion marks the manipulation (``segment``)."""

    @abstractmethod
    def object_point(self, data: mujoco.MjData) -> NDArray:
        """(3,) the manipulated object's centre, as a tracker would follow it."""

    @abstractmethod
    def plan(self, config: dict, data: mujoco.MjData) -> list[Waypoint]:
        """The demonstrators' waypoints for the configured scene (its state in ``data``)."""

    @abstractmethod
    def monitor(self, data: mujoco.MjData) -> Monitor:
        """A :class:`Monitor` of one episode, from its first state."""


def free_joint_addr(model: mujoco.MjModel, body: str) -> tuple[int, int]:
    """(qpos address, dof address) of ``body``'s free joint."""
    b = model.body(body)
    j = model.body_jntadr[b.id]
    return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])


def wrap_half_turn(angle: float) -> float:
    """An angle (rad) wrapped to [-pi/2, pi/2): the two fingers are symmetric, so a grasp
    yaw and the same yaw plus pi are one grasp."""
    return float((angle + np.pi / 2) % np.pi - np.pi / 2)


def yaw_quat(yaw: float) -> NDArray:
    """(4,) the quaternion (w, x, y, z) of a turn by ``yaw`` (rad) about z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def contacts(data: mujoco.MjData, a: set[int], b: set[int]) -> bool:
    """Whether any geom of ``a`` touches any geom of ``b``."""
    for i in range(data.ncon):
        c = data.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if (g1 in a and g2 in b) or (g1 in b and g2 in a):
            return True
    return False


def tcp_start(rng: np.random.Generator) -> list[float]:
    """The TCP's start position drawn over the workspace both tasks share (m)."""
    return [
        float(rng.uniform(-0.2, 0.0)),
        float(rng.uniform(0.40, 0.55)),
        float(rng.uniform(0.22, 0.32)),
    ]
