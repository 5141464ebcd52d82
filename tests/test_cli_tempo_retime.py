"""`egospeedup tempo` and `egospeedup retime` end to end, from the command line."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from egospeedup.episodes import read_robot_index
from egospeedup.phases import read_phase_table
from egospeedup.retime import retime_chunks
from egospeedup.synthetic import make_robot_file
from egospeedup.tempo import step_tempo


def read_tempo_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_tempo_table_matches_equations(tmp_path, robot_file, human_file, cli):
    out = tmp_path / "tempo.csv"
    rc, stdout, err = cli("tempo", robot_file, human_file, "-o", out)
    assert rc == 0, err
    assert "approach" in stdout and "tempo mean" in stdout
    rows = read_tempo_csv(out)
    assert list(rows[0])[:3] == ["demo", "phase", "tempo"]
    idx = read_robot_index(robot_file)
    human = read_phase_table(human_file)
    lh = human.lengths()
    assert len(rows) == len(idx.names) * 4
    for row in rows:
        e = idx.names.index(row["demo"])
        p = int(row["phase"])
        b = idx.episodes[e].boundaries
        lr = b[p + 1] - b[p]
        expected = max(1.0, float(np.mean(lr / lh[:, p])))
        assert float(row["tempo"]) == pytest.approx(expected, abs=1e-6)
        assert int(row["robot_len"]) == lr
        assert int(row["n_refs"]) == len(human.demos)
    meta = json.loads((tmp_path / "tempo.csv.json").read_text())
    assert meta["command"] == "tempo" and meta["config"]["agg"] == "mean"
    assert meta["inputs"]["human"]["sha256"]


def test_tempo_options_median_global_seconds_refs(tmp_path, robot_file, human_file, cli):
    idx = read_robot_index(robot_file)
    lh = read_phase_table(human_file).lengths()
    # global scope: one factor per episode = T_e / mean_m T_m, every phase
    assert (
        cli("tempo", robot_file, human_file, "-o", tmp_path / "g.csv", "--scope", "global")[0] == 0
    )
    rows = read_tempo_csv(tmp_path / "g.csv")
    T0 = idx.episodes[0].length
    expect = max(1.0, T0 / lh.sum(axis=1).mean())
    assert all(
        float(r["tempo"]) == pytest.approx(expect, abs=1e-6) for r in rows if r["demo"] == "demo_0"
    )
    # seconds: ratios scaled by 20 / 10
    cli(
        "tempo",
        robot_file,
        human_file,
        "-o",
        tmp_path / "s.csv",
        "--time-base",
        "seconds",
        "--human-fps",
        20,
    )
    cli("tempo", robot_file, human_file, "-o", tmp_path / "m.csv")
    s, m = read_tempo_csv(tmp_path / "s.csv"), read_tempo_csv(tmp_path / "m.csv")
    for a, b in zip(s, m):
        assert float(a["ratio"]) == pytest.approx(2 * float(b["ratio"]), rel=1e-6)
    # median
    cli("tempo", robot_file, human_file, "-o", tmp_path / "med.csv", "--agg", "median")
    row = read_tempo_csv(tmp_path / "med.csv")[0]
    lr0 = idx.episodes[0].boundaries[1]
    assert float(row["ratio"]) == pytest.approx(float(np.median(lr0 / lh[:, 0])), abs=1e-6)
    # refs: reproducible with the seed, different across seeds
    for name, seed in (("r1", 1), ("r1b", 1), ("r2", 2)):
        assert (
            cli(
                "tempo",
                robot_file,
                human_file,
                "-o",
                tmp_path / f"{name}.csv",
                "--refs",
                3,
                "--seed",
                seed,
            )[0]
            == 0
        )
    r1, r1b, r2 = (
        json.loads((tmp_path / f"{n}.csv.json").read_text())["config"]["references"]
        for n in ("r1", "r1b", "r2")
    )
    assert r1 == r1b and len(r1) == 3
    assert (tmp_path / "r1.csv").read_text() == (tmp_path / "r1b.csv").read_text()
    assert r1 != r2


def test_tempo_plot(tmp_path, robot_file, human_file, cli):
    png = tmp_path / "p.png"
    rc, _out, err = cli("tempo", robot_file, human_file, "-o", tmp_path / "t.csv", "--plot", png)
    assert rc == 0, err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_retime_copies_everything_and_adds_chunks(tmp_path, human_file, cli):
    src = make_robot_file(
        tmp_path / "robot.h5", episodes=3, seed=5, image_shape=(8, 8, 3), compression="gzip"
    )
    with h5py.File(src, "a") as f:  # robomimic extras must survive
        del f["mask"]
        f.create_group("mask").create_dataset("train", data=np.array([b"demo_0", b"demo_1"]))
        f["data"].attrs["env_args"] = json.dumps({"task": "x"})
    before = src.read_bytes()
    assert cli("tempo", src, human_file, "-o", tmp_path / "t.csv")[0] == 0
    rc, out, err = cli(
        "retime", src, "--tempo", tmp_path / "t.csv", "-o", tmp_path / "r.h5", "-H", 8
    )
    assert rc == 0, err
    assert src.read_bytes() == before  # input untouched
    tempo_rows = read_tempo_csv(tmp_path / "t.csv")
    with h5py.File(src) as fi, h5py.File(tmp_path / "r.h5") as fo:
        assert dict(fo["data"].attrs)["env_args"] == fi["data"].attrs["env_args"]
        assert list(fo["mask/train"][()]) == list(fi["mask/train"][()])
        for name in fi["data"]:
            gi, go = fi["data"][name], fo["data"][name]
            np.testing.assert_array_equal(
                gi.attrs["phase_boundaries"], go.attrs["phase_boundaries"]
            )
            assert go.attrs["num_samples"] == gi.attrs["num_samples"]
            for key in ("actions", "obs/joint_pos", "obs/gripper", "obs/agentview_image"):
                np.testing.assert_array_equal(gi[key][()], go[key][()])
                assert gi[key].dtype == go[key].dtype
            img_i, img_o = gi["obs/agentview_image"], go["obs/agentview_image"]
            assert img_o.chunks == img_i.chunks and img_o.compression == "gzip"
            a = gi["actions"][()]
            T = len(a)
            v_phase = [float(r["tempo"]) for r in tempo_rows if r["demo"] == name]
            v = step_tempo(gi.attrs["phase_boundaries"], v_phase)
            np.testing.assert_allclose(go["tempo"][()], v)
            chunks, pad = retime_chunks(a, v, 8)
            assert go["action_chunks"].shape == (T, 8, a.shape[1])
            np.testing.assert_array_equal(go["action_chunks"][()], chunks)
            np.testing.assert_array_equal(go["chunk_pad"][()], pad)
        d = fo["data"].attrs
        assert d["retime_method"] == "egospeedup" and d["retime_horizon"] == 8
        assert d["retime_source"] == str(src)
        prov = json.loads(d["retime_provenance"])
        assert prov["inputs"]["tempo_table"]["sha256"]
        assert prov["inputs"]["tempo_table"]["made_by"]["config"]["agg"] == "mean"
    assert "3 episodes" in out


def test_retime_factor_and_rerun_on_retimed_file(tmp_path, robot_file, cli):
    assert cli("retime", robot_file, "--factor", 2, "-o", tmp_path / "g2.h5")[0] == 0
    assert (
        cli("retime", tmp_path / "g2.h5", "--factor", 4, "-o", tmp_path / "g4.h5", "-H", 4)[0] == 0
    )
    with h5py.File(tmp_path / "g4.h5") as f:
        g = f["data/demo_0"]
        a = g["actions"][()]
        np.testing.assert_array_equal(g["action_chunks"][0, :2], a[[3, 7]])
        assert g["action_chunks"].shape[1] == 4 and np.all(g["tempo"][()] == 4.0)
        assert (
            f["data"].attrs["retime_method"] == "global" and f["data"].attrs["retime_factor"] == 4.0
        )


def test_retime_with_robot_phases_csv(tmp_path, human_file, cli):
    src = make_robot_file(tmp_path / "nob.h5", episodes=2, seed=1, with_boundaries=False)
    full = make_robot_file(tmp_path / "withb.h5", episodes=2, seed=1)
    idx = read_robot_index(full)
    from egospeedup.phases import write_phase_table

    bounds = {e.name: e.boundaries for e in idx.episodes}
    phases = write_phase_table(tmp_path / "rp.csv", bounds, idx.phase_names)
    rc, _, err = cli("tempo", src, human_file, "-o", tmp_path / "t.csv")
    assert rc == 1 and "--robot-phases" in err
    assert cli("tempo", src, human_file, "-o", tmp_path / "t.csv", "--robot-phases", phases)[0] == 0
    rc, _, err = cli(
        "retime",
        src,
        "--tempo",
        tmp_path / "t.csv",
        "-o",
        tmp_path / "o.h5",
        "--robot-phases",
        phases,
    )
    assert rc == 0, err
    # the tempo table carries start/end: retime needs no second --robot-phases
    rc, _, err = cli("retime", src, "--tempo", tmp_path / "t.csv", "-o", tmp_path / "o2.h5")
    assert rc == 0, err
    for out in ("o.h5", "o2.h5"):
        with h5py.File(tmp_path / out) as f:
            np.testing.assert_array_equal(
                f["data/demo_0"].attrs["phase_boundaries"], idx.episodes[0].boundaries
            )
    with h5py.File(tmp_path / "o.h5") as a, h5py.File(tmp_path / "o2.h5") as b:
        np.testing.assert_array_equal(
            a["data/demo_1/action_chunks"][()], b["data/demo_1/action_chunks"][()]
        )


def test_same_inputs_same_outputs(tmp_path, robot_file, human_file, cli):
    for n in ("a", "b"):
        cli("tempo", robot_file, human_file, "-o", tmp_path / f"{n}.csv")
        cli("retime", robot_file, "--tempo", tmp_path / f"{n}.csv", "-o", tmp_path / f"{n}.h5")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    with h5py.File(tmp_path / "a.h5") as fa, h5py.File(tmp_path / "b.h5") as fb:
        for name in fa["data"]:
            np.testing.assert_array_equal(
                fa["data"][name]["action_chunks"], fb["data"][name]["action_chunks"]
            )


def test_help_reads_and_light_imports(tmp_path, robot_file, human_file):
    code = (
        "import sys; from egospeedup.cli import main; "
        f"rc = main(['tempo', {str(robot_file)!r}, {str(human_file)!r}, '-o', {str(tmp_path / 't.csv')!r}]); "
        f"rc += main(['retime', {str(robot_file)!r}, '--tempo', {str(tmp_path / 't.csv')!r}, '-o', {str(tmp_path / 'r.h5')!r}]); "
        f"rc += main(['segment', {str(robot_file)!r}, '--object-key', 'joint_pos', '--tolerance', '0.001', '-o', {str(tmp_path / 's.csv')!r}]); "
        "heavy = [m for m in ('torch', 'mujoco', 'pyarrow', 'sklearn', 'av', 'scipy', 'matplotlib') "
        "if m in sys.modules]; print('HEAVY', heavy, rc)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "HEAVY [] 0" in res.stdout
    from egospeedup.cli import _command_names

    for args in ([], *([c] for c in sorted(_command_names()))):
        res = subprocess.run(
            [sys.executable, "-m", "egospeedup", *args, "--help"], capture_output=True, text=True
        )
        assert res.returncode == 0 and "Usage" in res.stdout
        # options show their element type, not a Python type; flags take no value; the
        # usage line names arguments in capitals, without typer's braces
        options = [ln for ln in res.stdout.splitlines() if "--" in ln]
        assert not any("list[" in ln for ln in options) and "<bool>" not in res.stdout, args
        usage = next(ln for ln in res.stdout.splitlines() if "Usage" in ln)
        assert "{" not in usage and "}" not in usage, usage
    usage = subprocess.run(
        [sys.executable, "-m", "egospeedup", "train", "--help"], capture_output=True, text=True
    ).stdout
    assert "train [OPTIONS] DATA..." in usage
    usage = subprocess.run(
        [sys.executable, "-m", "egospeedup", "eval", "--help"], capture_output=True, text=True
    ).stdout
    assert "eval [OPTIONS] [RUNS]..." in usage


def test_retime_link_writes_links_and_reports_a_moved_source(tmp_path, human_file, cli):
    src = make_robot_file(tmp_path / "big.h5", episodes=3, seed=1, image_shape=(32, 32, 3))
    rc, _, err = cli("tempo", src, human_file, "-o", tmp_path / "t.csv")
    assert rc == 0, err
    rc, _, err = cli(
        "retime", src, "--tempo", tmp_path / "t.csv", "-o", tmp_path / "l.h5", "--link"
    )
    assert rc == 0, err
    rc, _, err = cli("retime", src, "--tempo", tmp_path / "t.csv", "-o", tmp_path / "c.h5")
    assert rc == 0, err
    assert (tmp_path / "l.h5").stat().st_size < (tmp_path / "c.h5").stat().st_size / 4
    with h5py.File(tmp_path / "l.h5") as fl, h5py.File(tmp_path / "c.h5") as fc:
        g = fl["data/demo_1"]
        assert isinstance(g["obs"].get("agentview_image", getlink=True), h5py.ExternalLink)
        for key in ("obs/agentview_image", "next_obs/joint_pos", "action_chunks", "actions"):
            np.testing.assert_array_equal(g[key][()], fc["data/demo_1"][key][()])
        assert [x for x in fl["mask/train"][()]] == [x for x in fc["mask/train"][()]]
        assert fl["data"].attrs["env_args"] == fc["data"].attrs["env_args"]
    src.rename(tmp_path / "moved.h5")
    rc, _, err = cli("eval", "--task", "block", "--replay", tmp_path / "l.h5", "-o", tmp_path / "e")
    assert rc == 1 and "is a link (retime --link)" in err and "big.h5, which is missing" in err


def test_example_data_has_the_robomimic_layout():
    with h5py.File("data/example/robot.h5") as f:
        d = f["data"]
        assert json.loads(d.attrs["env_args"])["env_name"] == "synthetic"
        names = sorted(x.decode() for x in [*f["mask/train"][()], *f["mask/valid"][()]])
        assert names == sorted(d)
        g = d["demo_0"]
        np.testing.assert_array_equal(g["next_obs/joint_pos"][:-1], g["obs/joint_pos"][1:])


def test_progress_lines_for_logs_after_a_delay(capsys):
    from egospeedup.display import _LineProgress

    now = [0.0]
    bar = _LineProgress(20, "work", "ep", clock=lambda: now[0])
    for _ in range(4):  # 20 % done within the delay: quiet
        bar.update(1)
    assert capsys.readouterr().err == ""
    now[0] = 5.0
    for _ in range(16):
        bar.update(1)
    lines = capsys.readouterr().err.splitlines()
    assert lines == [f"work: {n}/20 eps ({5 * n}%)" for n in (6, 8, 10, 12, 14, 16, 18, 20)]


def test_retime_without_a_terminal_prints_no_bar(tmp_path, robot_file):
    out = tmp_path / "r.h5"
    argv = ["retime", str(robot_file), "--factor", "2", "-o", str(out)]
    res = subprocess.run(
        [sys.executable, "-m", "egospeedup", *argv],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    assert "\r" not in res.stderr and "|" not in res.stderr, res.stderr  # no tqdm in logs
    assert out.is_file()


def test_train_options_come_from_the_config(tmp_path, cli, robot_file):
    """Every TrainConfig field marked as an option is a `train` option with the field's
    default, and what is given lands in the run's config under the field's name."""
    import dataclasses

    from egospeedup.policy.config import TrainConfig

    res = subprocess.run(
        [sys.executable, "-m", "egospeedup", "train", "--help"],
        capture_output=True,
        text=True,
        env={**os.environ, "COLUMNS": "200"},
    )
    marked = [f for f in dataclasses.fields(TrainConfig) if "cli" in f.metadata]
    assert len(marked) >= 15
    for f in marked:
        flag = f.metadata["cli"]["flag"] or "--" + f.name.replace("_", "-")
        assert flag in res.stdout, flag
    given = {"lr": 0.002, "consistency_fraction": 0.25, "obs_steps": 1, "backbone": "mlp"}
    rc, _, err = cli(
        "train", robot_file, "-o", tmp_path / "r", "--steps", 2, "--batch-size", 4,
        "--threads", 1, "--lr", "0.002", "--consistency", "0.25", "--obs-steps", 1,
        "--backbone", "mlp", "--mlp-width", 16,
    )  # fmt: skip
    assert rc == 2 and "--mlp-width" in err  # a field without the mark is no option
    rc, _, err = cli(
        "train", robot_file, "-o", tmp_path / "r", "--steps", 2, "--batch-size", 4,
        "--threads", 1, "--lr", "0.002", "--consistency", "0.25", "--obs-steps", 1,
        "--backbone", "mlp",
    )  # fmt: skip
    assert rc == 0, err
    saved = json.loads((tmp_path / "r" / "config.json").read_text())["train"]
    assert {k: saved[k] for k in given} == given
    default = TrainConfig()
    assert saved["lr_final"] == default.lr_final and saved["device"] == default.device


def test_resampled_file_loads_in_robomimic_and_replays_at_its_tempo(tmp_path, cli):
    """`retime --resample` writes an ordinary robomimic-layout file at the tempo: robomimic's
    own SequenceDataset reads it, and executing its actions one per control step does the
    task in the simulation (3 Block demonstrations at their EgoSpeedUp tempo)."""
    pytest.importorskip("robomimic")
    import robomimic.utils.dataset as RD
    import robomimic.utils.obs_utils as RO

    from egospeedup.resample import resample_boundaries, resample_instants, resample_rows

    # the instants by hand: T = 8, tempo 2 then 1 -> 0, 2, 4, 5, 6, 7
    v = np.array([2, 2, 2, 2, 1, 1, 1, 1], float)
    np.testing.assert_allclose(resample_instants(v), [0, 2, 4, 5, 6, 7])
    np.testing.assert_allclose(resample_instants(np.full(6, 2.0)), [0, 2, 4, 5])  # end kept
    np.testing.assert_array_equal(resample_boundaries([0, 3, 8], [0, 2, 4, 5, 6, 7]), [0, 2, 6])
    np.testing.assert_allclose(resample_rows(np.arange(8.0)[:, None], [0, 2.5])[:, 0], [0, 2.5])
    assert resample_rows(np.arange(8)[:, None], [2.5]).tolist() == [[2]]  # integers: floor

    root = Path(__file__).resolve().parents[1] / "data" / "block"
    tempo, res = tmp_path / "tempo.csv", tmp_path / "res.h5"
    assert cli("tempo", root / "robot.h5", root / "human.csv", "-o", tempo)[0] == 0
    rc, _, err = cli("retime", root / "robot.h5", "--tempo", tempo, "--resample", "-o", res)
    assert rc == 0, err
    with h5py.File(root / "robot.h5") as f, h5py.File(res) as g:
        keys = sorted(f["data/demo_0/obs"])
        n_in = sum(len(f["data"][d]["actions"]) for d in f["data"])
        n_out = sum(len(g["data"][d]["actions"]) for d in g["data"])
        assert n_out < 0.8 * n_in and g["data"].attrs["total"] == n_out
        e = g["data/demo_0"]
        s = e["source_step"][()]
        np.testing.assert_allclose(
            e["obs/joint_pos"][3], resample_rows(f["data/demo_0/obs/joint_pos"][()], s[3:4])[0]
        )
        assert e["dones"][-1] == 1 and e["dones"][:-1].sum() == 0
        np.testing.assert_array_equal(e["next_obs/joint_pos"][:-1], e["obs/joint_pos"][1:])
    RO.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": keys}})
    ds = RD.SequenceDataset(
        hdf5_path=str(res), obs_keys=keys, dataset_keys=("actions", "rewards", "dones"),
        seq_length=16, pad_seq_length=True, hdf5_cache_mode=None, hdf5_use_swmr=False,
    )  # fmt: skip
    assert len(ds) == n_out
    item = ds[5]
    assert item["actions"].shape == (16, 7) and item["obs"]["joint_pos"].shape[-1] == 6
    # replayed one action per control step (tempo 1 over the resampled file): the task is done
    plain = tmp_path / "plain.h5"
    assert cli("retime", res, "--factor", 1, "-o", plain)[0] == 0
    rc, _, err = cli(
        "eval", "--task", "block", "--replay", plain, "--episodes", 3, "-o", tmp_path / "rp"
    )
    assert rc == 0, err
    trials = json.loads((tmp_path / "rp" / "eval.json").read_text())["trials"]
    assert [t["success"] for t in trials] == [True, True, True]
    nominal = tmp_path / "nominal.h5"
    assert cli("retime", root / "robot.h5", "--factor", 1, "-o", nominal)[0] == 0
    rc, _, err = cli(
        "eval", "--task", "block", "--replay", nominal, "--episodes", 3, "-o", tmp_path / "rn"
    )  # fmt: skip
    assert rc == 0, err
    slow = json.loads((tmp_path / "rn" / "eval.json").read_text())["trials"]
    assert sum(t["steps"] for t in trials) < 0.8 * sum(t["steps"] for t in slow)  # at the tempo


def test_cli_imports_inside_commands_only_what_would_slow_every_start():
    """A command imports a library module inside its function only when that module
    loads torch or MuJoCo; everything else is imported at the top of its cli module."""
    import ast

    inner = set()
    for path in (Path(__file__).resolve().parents[1] / "egospeedup" / "cli").glob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for fn in (n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, ast.ImportFrom) and node.module.startswith("egospeedup"):
                    inner.add(node.module)
    assert inner
    for module in sorted(inner):
        code = f"import sys, {module}; print('torch' in sys.modules or 'mujoco' in sys.modules)"
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert res.stdout.strip() == "True", f"{module} is light: import it at the top"


def test_retime_refuses_a_table_whose_phase_names_are_not_the_files(
    tmp_path, cli, robot_file, human_file
):
    rc, _, err = cli("tempo", robot_file, human_file, "-o", tmp_path / "tempo.csv")
    assert rc == 0, err
    rows = (tmp_path / "tempo.csv").read_text().splitlines()
    head = rows[0].split(",")
    col = head.index("phase_name")
    first = rows[1].split(",")
    first[col] = "somewhere_else"
    (tmp_path / "relabelled.csv").write_text(
        "\n".join([rows[0], ",".join(first), *rows[2:]]) + "\n"
    )
    rc, _, err = cli(
        "retime", robot_file, "--tempo", tmp_path / "relabelled.csv", "-o", tmp_path / "r.h5"
    )
    assert rc != 0 and "relabelled.csv" in err and "line 2" in err
    assert "named 'somewhere_else'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r.h5").exists()


def test_retime_names_short_episodes_and_refuses_nan_observations(tmp_path, cli):
    from egospeedup.synthetic import make_robot_file

    short = make_robot_file(tmp_path / "short.h5", episodes=3, phase_means=(2, 2, 2, 2), seed=1)
    rc, _, err = cli("retime", short, "--factor", 2, "-o", tmp_path / "s.h5")
    assert rc == 0, err
    assert "mostly padding at H=16" in err and "steps," in err  # named, with the share
    nan = make_robot_file(tmp_path / "nan.h5", episodes=2, seed=2)
    with h5py.File(nan, "r+") as f:
        name = sorted(f["data"])[1]
        key = next(k for k in f["data"][name]["obs"] if f["data"][name]["obs"][k].dtype.kind == "f")
        ds = f["data"][name]["obs"][key]
        v = ds[()]
        v.reshape(v.shape[0], -1)[3, 0] = np.nan
        ds[...] = v
    before = nan.read_bytes()
    rc, _, err = cli("retime", nan, "--factor", 2, "-o", tmp_path / "n.h5")
    assert rc != 0 and f"episode {name!r}" in err and f"obs/{key} is not finite at step 3" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "n.h5").exists()
    assert nan.read_bytes() == before  # the input is never modified
