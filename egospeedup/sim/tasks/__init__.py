"""The simulated tasks, one module each (``block.py``, ``rope.py``), and their registry.

A task module defines a :class:`~egospeedup.sim.tasks.base.Task` subclass and names it
``TASK``; the registry finds every such module of this package, so adding a task is
adding its module (docs/layout.md, "Adding a task"). Everything else reads a task
through :func:`get` (a new instance) or :func:`task_class` (its description: phases,
failure kinds, time limit, demonstrator pace) and :func:`names`.

Importing this package loads numpy only (the task modules import MuJoCo where they build
or read a scene).
"""

from __future__ import annotations

import importlib
import pkgutil

import numpy as np

from egospeedup.sim.tasks.base import ARM_FAILURES, Task

_REGISTRY: dict[str, type[Task]] = {}


def _discover() -> None:
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name == "base" or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        cls = getattr(module, "TASK", None)
        if cls is not None:
            register(cls)


def register(cls: type[Task]) -> type[Task]:
    """Add a task class to the registry under ``cls.name`` (returns it: a decorator).

    Raises:
        ValueError: another class is registered under that name, or the class does not
            describe itself (name, phase names, failure kinds).
    """
    for attr in ("name", "phase_names", "failure_kinds", "grasp_failure", "grasp_target_key"):
        if not hasattr(cls, attr):
            raise ValueError(f"task class {cls.__name__} has no {attr}")
    if cls.grasp_failure not in cls.failure_kinds:
        raise ValueError(
            f"task {cls.name!r}: grasp_failure {cls.grasp_failure!r} is not one of its "
            f"failure_kinds {cls.failure_kinds}"
        )
    have = _REGISTRY.get(cls.name)
    if have is not None and have is not cls:
        raise ValueError(f"a task named {cls.name!r} is registered already ({have.__name__})")
    _REGISTRY[cls.name] = cls
    return cls


def unregister(name: str) -> None:
    """Remove a task from the registry (tests that register a toy task)."""
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    """The registered tasks' names, in registry order."""
    return tuple(_REGISTRY)


def check(name: str) -> str:
    """``name`` if it is a task; else UsageError listing the tasks (the one such check)."""
    if name not in _REGISTRY:
        from egospeedup.errors import UsageError

        raise UsageError(f"unknown task {name!r}; expected one of {', '.join(_REGISTRY)}")
    return name


def task_class(name: str) -> type[Task]:
    """The class of task ``name`` (its description without building anything).

    Raises:
        UsageError: an unknown task, listing the known ones.
    """
    return _REGISTRY[check(name)]


def failure_kinds(name: str) -> tuple[str, ...]:
    """Every failure a trial of task ``name`` can end in, in table order: the task's own,
    then :data:`~egospeedup.sim.tasks.base.ARM_FAILURES`."""
    return task_class(name).failure_kinds + ARM_FAILURES


def get(name: str) -> Task:
    """A new instance of task ``name`` (one per simulation).

    Raises:
        UsageError: an unknown task, listing the known ones.
    """
    return task_class(name)()


def phase_names(name: str) -> tuple[str, ...]:
    """Task ``name``'s phase names (the phase schema of its data)."""
    return task_class(name).phase_names


EVAL_SEED_KEY = 915_273_641
"""Root of the held-out evaluation configurations; demonstrations never draw from it."""


def eval_configs(task: str, n: int, first: int = 0) -> list[dict]:
    """The task's fixed held-out evaluation configurations: ``n`` of them from index
    ``first`` (each drawn from its own index, so configuration ``i`` is the same in any
    range)."""
    t = get(task)
    return [
        t.sample_config(np.random.default_rng([EVAL_SEED_KEY, i])) for i in range(first, first + n)
    ]


_discover()

__all__ = ["Task", "check", "eval_configs", "get", "names", "phase_names", "register", "task_class"]
