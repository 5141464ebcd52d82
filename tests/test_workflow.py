"""The methods registry, `egospeedup methods`, and the paper workflow on Snakemake."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from egospeedup import methods as M

ROOT = Path(__file__).resolve().parents[1]
SNAKEFILE = ROOT / "experiments" / "paper" / "Snakefile"
PROFILE = ROOT / "experiments" / "paper" / "profiles" / "local"
CONFIG = ROOT / "experiments" / "paper" / "config.yaml"


def config_tasks() -> list[str]:
    import yaml

    return list(yaml.safe_load(CONFIG.read_text())["tasks"])


def snake(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "snakemake", "-s", str(SNAKEFILE), "--profile", str(PROFILE)]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=cwd, timeout=600)


def job_counts(text: str) -> dict[str, int]:
    """Snakemake's 'Job stats' table -> rule: count."""
    out = {}
    for m in re.finditer(r"^(\w+)\s+(\d+)$", text, re.MULTILINE):
        if m.group(1) != "total":
            out[m.group(1)] = int(m.group(2))
    return out


# ---------------------------------------------------------------------------- registry
def test_registry_entries_are_complete_and_consistent():
    labels = list(M.REGISTRY)
    assert len(labels) == len(set(labels))
    assert [m.label for m in M.in_table("I")] == [
        "nominal",
        "global2x",
        "global4x",
        "demospeedup",
        "speedaug",
        "autospeed",
        "egospeedup",
    ]  # fmt: skip  (the paper's Table I order)
    assert [m.label for m in M.in_table("II")] == ["ego_global", "ego_m5", "ego_m10", "ego_median"]
    for m in M.REGISTRY.values():
        assert m.table in M.TABLES and m.name and m.summary
        if m.data == "retimed":
            assert m.retime, m.label
            assert (m.tempo_table is not None) == ("{tempo}" in m.retime), m.label
        else:
            assert not m.retime
            assert m.data == "robot" or M.REGISTRY[m.data].data == "retimed", m.label
        if m.tempo_table is not None:
            assert m.tempo_table in M.TEMPO_TABLES
        if m.table == "beyond":
            assert m.base in M.REGISTRY, m.label  # a variant names what it changes
    assert M.REFERENCE == "nominal" and M.OURS == "egospeedup"
    assert M.get("speedaug").speed_aug == (1.0, 3.0)
    assert M.get("autospeed").tempo_source == "run" and M.get("autospeed").family == "autospeed"
    assert M.get("nominal").tempo_source == "none"
    assert M.get("egospeedup_obs").data_label() == "egospeedup"


def test_report_reads_its_rows_from_the_registry():
    from egospeedup.eval.report import ABLATIONS, BEYOND, METHOD_NAMES

    assert list(METHOD_NAMES) == [m.label for m in M.in_table("I")]
    assert [label for label, _ in ABLATIONS] == [m.label for m in M.in_table("II")]
    assert list(BEYOND) == [m.label for m in M.in_table("beyond")]


def test_no_method_label_is_spelled_out_in_the_library_outside_the_registry():
    """The labels that are not also words of the code (the package name, a config
    field): none appears as a string anywhere in egospeedup/ but the methods package (the
    registry and the families' own modules, which name their family) and retime.py (it
    writes the file contract's ``retime_method`` values, egospeedup / global /
    demospeedup)."""
    distinct = [m.label for m in M.REGISTRY.values() if m.label not in ("egospeedup", "autospeed")]
    pattern = re.compile("|".join(rf"[\"']{re.escape(x)}[\"']" for x in distinct))
    for path in (ROOT / "egospeedup").rglob("*.py"):
        if path.name == "retime.py" or "methods" in path.relative_to(ROOT / "egospeedup").parts:
            continue
        hits = pattern.findall(path.read_text(encoding="utf-8"))
        assert not hits, f"{path.relative_to(ROOT)} spells out {hits}"


def test_methods_command(cli):
    rc, out, err = cli("methods")
    assert rc == 0, err
    for label in M.REGISTRY:
        assert re.search(rf"^{label}\s", out, re.MULTILINE), label
    rc, out, _ = cli("methods", "--table", "II")
    assert rc == 0 and "ego_median" in out and "global2x" not in out
    rc, out, _ = cli("methods", "ego_ramp")
    assert rc == 0 and "retime --tempo tempo.csv --ramp 10" in out and "egospeedup" in out
    rc, _, err = cli("methods", "nope")
    assert rc == 2 and "unknown method 'nope'; expected one of nominal" in err
    assert M.select(["obs", "nominal", "egospeedup_obs"])[:2] == ["egospeedup_obs", "global2x_obs"]
    assert "nominal" in M.select(["obs", "nominal"])
    rc, _, err = cli("methods", "--table", "III")
    assert rc == 2 and "expected one of I, II, beyond" in err


# ---------------------------------------------------------------------------- workflow
def test_tracked_evaluations_and_shipped_policies_leave_only_the_rest_to_run():
    """A fresh clone holds the tracked eval.json files and the shipped policies: the plan
    evaluates only what no tracked evaluation covers, and trains only the methods whose
    policies are not shipped (an execution-time method runs Nominal's)."""
    # the default: every task of the config, the tables beside Table I too
    r = snake("--dry-run", "--quiet", "rules")
    assert r.returncode == 0, r.stderr + r.stdout
    todo = [
        (t, m)
        for t in config_tasks()
        for m in (*M.GROUPS["paper"], *M.GROUPS["obs"], *M.GROUPS["exec"])
        if not (ROOT / "runs" / "paper" / t / "eval" / m / "eval.json").is_file()
    ]
    counts = job_counts(r.stdout + r.stderr)
    assert counts.get("evaluate", 0) == len(todo)

    def shipped(t, m):
        root = ROOT / "data" / "policies" / "paper" / t / m
        return all((root / f"seed{s}" / "config.json").is_file() for s in (0, 1))

    owners = {(t, m if M.get(m).trains else M.get(m).base) for t, m in todo}
    trains = [(t, m) for t, m in owners if not shipped(t, m)]
    assert counts.get("train", 0) == 2 * len(trains)  # two training seeds each


def test_the_full_plan_comes_from_the_registry(tmp_path):
    r = snake(
        "--dry-run", "--quiet", "rules",
        "--config", f"out={tmp_path / 'runs'}", "methods=[paper,beyond]",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr + r.stdout
    counts = job_counts(r.stdout + r.stderr)
    every = [m for m in M.REGISTRY.values() if m.table != "exec"]
    tables = {m.tempo_table for m in every if m.tempo_table}
    n = len(config_tasks())

    def shipped(t, m):  # shipped policies are evaluated as they are, never retrained
        root = ROOT / "data" / "policies" / "paper" / t / m.label
        return all((root / f"seed{s}" / "config.json").is_file() for s in (0, 1))

    trained = [(t, m) for t in config_tasks() for m in every if not shipped(t, m)]
    needed = {(t, m.label) for t, m in trained if m.data == "retimed"}  # retimed files
    needed |= {(t, m.base) for t, m in trained if m.base and M.get(m.base).data == "retimed"}
    assert counts["train"] == len(trained) * 2  # methods x seeds x tasks
    assert counts["evaluate"] == len(every) * n
    assert counts["retime"] == len(needed)
    assert counts["tempo"] == len(tables) * n
    assert counts["proxy"] == counts["labels"] == n
    assert counts["report"] == 1
    assert counts["report_beside"] == 1  # Rope (short drag), beside Table I (config.yaml beside)


def test_execution_time_methods_train_nothing(tmp_path):
    """The exec_* methods evaluate Nominal's policies (the shipped ones where they are
    there, else the workflow's own Nominal): one evaluation each, no training of theirs."""
    r = snake(
        "--dry-run", "--quiet", "rules",
        "--config", f"out={tmp_path / 'runs'}", "methods=[exec]",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr + r.stdout
    counts = job_counts(r.stdout + r.stderr)
    unshipped = [
        t
        for t in config_tasks()
        if not all(
            (
                ROOT / "data" / "policies" / "paper" / t / "nominal" / f"seed{s}" / "config.json"
            ).is_file()
            for s in (0, 1)
        )
    ]
    n = len(config_tasks())
    assert counts["evaluate"] == len(M.GROUPS["exec"]) * n
    assert counts.get("train", 0) == 2 * len(unshipped)  # Nominal's, once, where not shipped
    assert counts["tempo"] == n  # exec_ego_*: EgoSpeedUp's tempo table per task


def test_labels_already_there_need_no_proxy(tmp_path):
    """A labels.csv under OUT (tracked once made) is never redone: DemoSpeedup's variant
    retimes from it, with no proxy training and no sampling."""
    target = str(tmp_path / "block" / "eval" / "demospeedup_obs" / "eval.json")
    args = (target, "--dry-run", "--quiet", "rules", "--config", f"out={tmp_path}")
    counts = job_counts((r := snake(*args)).stdout + r.stderr)
    assert counts["proxy"] == counts["labels"] == 1 and counts["train"] == 2, counts
    (tmp_path / "block").mkdir(parents=True)
    (tmp_path / "block" / "labels.csv").write_text("demo,step,entropy,label\n")
    r = snake(*args)
    assert r.returncode == 0, r.stderr + r.stdout
    counts = job_counts(r.stdout + r.stderr)
    assert "proxy" not in counts and "labels" not in counts, counts
    assert counts["retime"] == 1 and counts["train"] == 2 and counts["evaluate"] == 1


def test_a_tempo_table_is_made_again_over_a_stale_sidecar(tmp_path):
    """A tempo table whose CSV is gone but whose provenance sidecar stayed (a run cleared by
    Snakemake, a file deleted by hand) is made again: the workflow owns its outputs and
    passes --force, where the command alone would refuse to replace the sidecar."""
    (tmp_path / "block").mkdir()
    stale = tmp_path / "block" / "tempo.csv.json"
    stale.write_text("{}")
    r = snake(str(tmp_path / "block" / "tempo.csv"), "--cores", "1", "--config", f"out={tmp_path}")
    assert r.returncode == 0, r.stderr + r.stdout
    assert (tmp_path / "block" / "tempo.csv").is_file()
    assert json.loads(stale.read_text())["command"] == "tempo"


def test_an_unknown_method_in_the_config_is_one_line(tmp_path):
    r = snake("--dry-run", "--config", f"out={tmp_path}", "methods=[nominal,nope]")
    assert r.returncode != 0
    assert (
        "unknown method 'nope'; expected a group (paper, obs, beyond, exec)" in r.stdout + r.stderr
    )


def test_an_interrupted_training_resumes_from_its_checkpoint(tmp_path, cli):
    import csv

    from egospeedup.policy.checkpoint import checkpoint_step
    from egospeedup.policy.config import TrainConfig
    from egospeedup.policy.train import train
    from egospeedup.synthetic import make_robot_file

    data, out = tmp_path / "data", tmp_path / "runs"
    (data / "block").mkdir(parents=True)
    make_robot_file(data / "block" / "robot.h5", episodes=4, seed=1)
    (out / "block").mkdir(parents=True)
    assert cli("retime", data / "block" / "robot.h5", "--factor", 1, "-o", out / "block" / "nominal.h5")[0] == 0  # fmt: skip
    run = out / "block" / "policies" / "nominal" / "seed0"
    cfg = TrainConfig(steps=8, device="cpu", threads=1, checkpoint_every=4, log_every=2)
    r = train(out / "block" / "nominal.h5", run, cfg, stop_after=4)  # as if killed at step 4+
    assert r.step == 4 and checkpoint_step(run / "checkpoint.pt") == 4
    log = run / "train_log.csv"
    rows = list(csv.reader(log.open()))
    rows[1][1] = "9.999999"  # a mark in the rows before the interruption
    with log.open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)
    target = str(run / "loss.png")
    r = snake(
        target, "--config", f"out={out}", f"data={data}", "tasks=[block]", "steps={block: 8}",
        "seeds=[0]", "methods=[nominal]",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr + r.stdout
    assert checkpoint_step(run / "checkpoint.pt") == 8
    kept = list(csv.reader(log.open()))
    assert kept[1][1] == "9.999999"  # resumed: the rows up to step 4 are the old ones
    assert [int(x[0]) for x in kept[1:]] == [2, 4, 8]  # (the CLI logs every 100 steps)
    again = snake(target, "--dry-run", "--config", f"out={out}", f"data={data}", "tasks=[block]",
                  "steps={block: 8}", "seeds=[0]", "methods=[nominal]")  # fmt: skip
    assert "Nothing to be done" in again.stdout + again.stderr


@pytest.mark.slow
def test_paper_smoke_runs_the_whole_workflow_and_a_second_run_does_nothing(tmp_path):
    r = subprocess.run(
        ["make", "paper-smoke", f"SMOKE={tmp_path / 'smoke'}"],
        capture_output=True, text=True, cwd=ROOT, timeout=1800,  # 6-7 min on 2 cores
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "second run has nothing to do" in r.stdout
    assert (tmp_path / "smoke" / "runs" / "logs" / "warm.log").is_file()  # one server ran them
    assert (tmp_path / "smoke" / "runs" / "table1.md").is_file()
    assert (tmp_path / "smoke" / "runs" / "table1_beyond.md").is_file()
    assert (tmp_path / "smoke" / "runs" / "table1_exec.md").is_file()
    assert (tmp_path / "smoke" / "runs" / "speeds.md").is_file()


def test_train_resume_checks_the_options_given_not_their_defaults(tmp_path, cli):
    """An option given on the command line counts as set even at its default value."""
    from egospeedup.synthetic import make_robot_file

    data = make_robot_file(tmp_path / "r.h5", episodes=3, seed=2)
    run = tmp_path / "run"
    common = ["--steps", "4", "--batch-size", "16", "--threads", "1", "--device", "cpu"]
    rc, _, err = cli(
        "train", data, "-o", run, "--obs-steps", "3", "--checkpoint-every", "2", *common
    )
    assert rc == 0, err
    rc, _, err = cli("train", data, "-o", run, "--resume", "--obs-steps", "2", *common[:1], "6")
    assert rc == 2 and "--resume cannot change --obs-steps" in err and "obs_steps=3" in err
    rc, _, err = cli("train", data, "-o", run, "--resume", "--steps", "6", *common[2:])
    assert rc == 0, err


def test_typed_method_fields_render_the_options():
    """A method is typed fields (Retime, Train, Execute); the command-line options the
    workflow runs are rendered from them, in a fixed order."""
    from egospeedup.methods import Execute, Retime, Train

    assert Retime(factor=2).args() == ("--factor", "2")
    assert Retime(tempo=True, ramp=10).args() == ("--tempo", "{tempo}", "--ramp", "10")
    assert Retime(tempo=True, resample=True).args() == ("--tempo", "{tempo}", "--resample")
    assert Retime(labels=True).args() == ("--labels", "{labels}")
    assert Train(speed_aug=(1.0, 3.0), obs_spacing="tempo").args() == (
        "--speed-aug", "1:3", "--obs-spacing", "tempo",
    )  # fmt: skip
    assert Train(obs_steps=1).args() == ("--obs-steps", "1")
    assert Execute(tempo=2.0, history="substep").args() == (
        "--exec-tempo", "2", "--exec-history", "substep",
    )  # fmt: skip
    assert Execute().args() == ("--exec-tempo", "{tempo}", "--exec-history", "recorded")
    m = M.get("speedaug_obs")
    assert m.train == ("--speed-aug", "1:3", "--obs-spacing", "tempo") and m.speed_aug == (1, 3)
    e = M.get("exec_ego_interp")
    assert not e.trains and e.exec_tempo is None and e.exec_history == "interpolated"


def test_a_resampled_method_reads_its_tempo_from_its_base_retimed_file():
    """A resampled file holds no per-step tempo: the tempo figure reads its base's file."""
    assert M.REGISTRY["ego_resampled"].tempo_label() == "egospeedup"
    for label, m in M.REGISTRY.items():
        if m.make is None or not m.make.resample:
            assert m.tempo_label() == label
