"""Adding a task is one module: a toy task (``toy_task.py``) registered and taken through
the simulation, both demonstrators, ``collect``, ``tempo`` and ``retime``, with the
"reset, step, no NaN" checks every task gets (docs/layout.md, "Adding a task")."""

from __future__ import annotations

import numpy as np
import pytest

from egospeedup.sim import tasks


@pytest.fixture
def cube():
    from tests.toy_task import TASK

    tasks.register(TASK)
    yield TASK
    tasks.unregister(TASK.name)


@pytest.mark.parametrize("name", tasks.names())
def test_every_task_resets_and_steps_without_nan(name):
    from egospeedup.sim.env import UR5eEnv

    env = UR5eEnv(name)
    obs = env.reset_to(tasks.eval_configs(name, 1)[0])
    hold = np.concatenate([obs["joint_pos"], [0.0]])
    for _ in range(5):
        obs = env.step(hold)
    assert all(np.isfinite(v).all() for v in obs.values())
    assert tasks.task_class(name).grasp_target_key in obs
    ok, kind = env.task.monitor(env.data).outcome()
    assert not ok and kind in tasks.task_class(name).failure_kinds


def test_the_registry_refuses_a_task_that_does_not_describe_itself(cube):
    class Bad(cube):
        grasp_failure = "dropping"

    with pytest.raises(ValueError, match="grasp_failure 'dropping'"):
        tasks.register(Bad)
    with pytest.raises(ValueError, match="registered already"):
        tasks.register(type("Other", (cube,), {}))
    from egospeedup.errors import UsageError

    with pytest.raises(UsageError, match=r"expected one of block, .*cube"):
        tasks.get("nope")


def test_a_toy_task_module_runs_through_sim_demos_collect_tempo_retime(cube, tmp_path, cli):
    from egospeedup.sim.collect import collect
    from egospeedup.sim.demos import HandEnv, run_human_demo, run_robot_demo
    from egospeedup.sim.env import UR5eEnv

    assert "cube" in tasks.names() and tasks.phase_names("cube")[2] == "carry"
    env = UR5eEnv("cube")
    cfg = tasks.eval_configs("cube", 1)[0]
    obs = env.reset_to(cfg)
    assert obs["cube_rel"].shape == (3,) and np.isfinite(obs["cube_poses"]).all()
    ep = run_robot_demo(env, cfg, np.random.default_rng(0))
    assert ep.success, ep.failure
    human = run_human_demo(HandEnv("cube"), cfg)
    assert human.success and len(human.actions) < len(ep.actions)  # the human is faster

    s = collect("cube", 3, 3, seed=0, out_dir=tmp_path / "data", workers=1)
    assert s.robot_kept == 3 and s.human_kept == 3
    code, _, err = cli("tempo", s.robot_path, s.human_path, "-o", tmp_path / "tempo.csv")
    assert code == 0, err
    import csv

    rows = list(csv.DictReader((tmp_path / "tempo.csv").open()))
    assert [r["phase_name"] for r in rows[:4]] == list(tasks.phase_names("cube"))
    assert all(float(r["tempo"]) >= 1.0 for r in rows)
    code, _, err = cli(
        "retime", s.robot_path, "--tempo", tmp_path / "tempo.csv", "-o", tmp_path / "cube.h5"
    )
    assert code == 0, err
    assert (tmp_path / "cube.h5").is_file()
