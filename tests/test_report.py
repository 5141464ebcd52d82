"""Table I / Table II and the report command, from hand-made eval.json files."""

from __future__ import annotations

import json

import pytest

from egospeedup.eval.report import load_evaluation, table1, table2


def _eval(path, task, methods, seed=0, run_dirs=None):
    """methods: label -> list of (success, time) over configs 0..n-1 (member 0, sampling
    seed ``seed``); ``run_dirs``: label -> the run folders eval recorded (default
    runs/<label>)."""
    trials, runs = [], []
    run_dirs = run_dirs or {}
    for label, res in methods.items():
        for c, (ok, t) in enumerate(res):
            trials.append(
                {
                    "run": label,
                    "config": c,
                    "member": 0,
                    "seed": seed,
                    "success": ok,
                    "time": t if ok else None,
                    "failure": None if ok else "picking",
                }
            )
        runs.append(
            {
                "label": label,
                "trials": len(res),
                "failures": {"picking": 0},
                "run_dirs": run_dirs.get(label, [f"runs/{label}"]),
            }
        )
    path.mkdir(parents=True, exist_ok=True)
    (path / "eval.json").write_text(
        json.dumps(
            {"provenance": {"config": {"task": task}, "inputs": {}}, "runs": runs, "trials": trials}
        )
    )
    return path


@pytest.fixture
def evals(tmp_path):
    n = 12
    block = _eval(
        tmp_path / "b",
        "block",
        {
            "nominal": [(True, 10.0)] * 6 + [(False, None)] * 6,
            "egospeedup": [(True, 5.0)] * 12,
            "ego_global": [(True, 6.0)] * 9 + [(False, None)] * 3,
        },
    )
    rope = _eval(
        tmp_path / "r",
        "rope",
        {
            "nominal": [(True, 20.0)] * 12,
            "egospeedup": [(True, 10.0)] * 6 + [(False, None)] * 6,
            "ego_global": [(True, 12.0)] * n,
        },
    )
    return [load_evaluation(block), load_evaluation(rope)]


def test_table1_numbers_by_hand(evals):
    t = table1(evals)
    rows = {
        r.split("|")[1].strip(): [c.strip() for c in r.split("|")[2:-1]]
        for r in t.splitlines()
        if r.startswith("| ") and "---" not in r
    }
    nom, ego = rows["nominal"], rows["**egospeedup**"]
    # block: nominal 6/12, 10 s; egospeedup 12/12 (best, bold), 5 s, speedup 2x
    assert nom[0].startswith("6/12 (50%)") and nom[1] == "10.00" and nom[3].startswith("1.00x")
    assert ego[0] == "**12/12 (100%)**" and ego[1] == "5.00" and ego[3] == "2.00x"
    # Total success pooled: nominal 18/24, egospeedup 18/24; ego_global 21/24 is the best
    assert nom[8].startswith("18/24 (75.0%)") and rows["ego_global"][8] == "**21/24 (87.5%)**"
    # Total speedup = mean(nominal means) / mean(method means) = 15 / 7.5
    assert ego[9] == "2.00x"
    # egospeedup beats nominal on block success (0 vs 1 on 6 of 12 paired trials): marked
    assert nom[0].endswith("\\*")
    # on rope nominal succeeds more; no mark there
    assert not nom[4].endswith("\\*")


def test_table2_differences(evals):
    t = table2(evals, [("ego_global", "w/ Global Tempo"), ("ego_m5", "w/ M=5")])
    lines = [r for r in t.splitlines() if r.startswith("| ") and "---" not in r][1:]
    assert lines[0] == "| **egospeedup** | 75.0% | 7.50 |"  # 18/24; (5 + 10) / 2
    # 21/24; (6 + 12) / 2 = 9; slower on every pair both succeeded: significant (\\*)
    assert lines[1] == "| w/ Global Tempo | +12.5 pp | +1.50\\* |"
    assert lines[2] == "| w/ M=5 | not evaluated | - |"


def test_report_command_merges_per_method_evals(tmp_path, cli):
    a = _eval(tmp_path / "a", "block", {"nominal": [(True, 10.0)] * 4})
    b = _eval(tmp_path / "b", "block", {"egospeedup": [(True, 5.0)] * 4})
    rc, out, err = cli("report", a, b, "-o", tmp_path / "out")
    assert rc == 0, err
    assert "4/4 (100%)" in out and (tmp_path / "out" / "table2.md").is_file()
    assert (tmp_path / "out" / "failures.png").stat().st_size > 0
    rc, _, err = cli("report", a, a, "-o", tmp_path / "o2")
    assert rc == 2 and "on the same trials" in err and "once per task and trial" in err


def _tempo_file(path, tempos):
    """A retimed-file stand-in: /data/demo_<i>/tempo for each per-step tempo list."""
    import h5py
    import numpy as np

    with h5py.File(path, "w") as f:
        for i, v in enumerate(tempos):
            f.create_dataset(f"data/demo_{i}/tempo", data=np.asarray(v, float))
    return path


def test_report_tempo_figure_sources_and_tempo_data(tmp_path, cli, monkeypatch):
    import egospeedup.eval.report as R

    a = _eval(tmp_path / "a", "block", {"nominal": [(True, 10.0)] * 4})
    b = _eval(
        tmp_path / "b",
        "block",
        {
            "egospeedup": [(True, 5.0)] * 4,
            "speedaug": [(True, 6.0)] * 4,
            "global2x": [(True, 5.0)] * 4,
        },
    )
    # speedaug's run is at hand (its config.json names its range); the others are not
    run = tmp_path / "runs" / "speedaug" / "seed0"
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"train": {"speed_aug": [1.0, 3.0]}}))
    d = json.loads((b / "eval.json").read_text())
    d["provenance"]["inputs"] = {
        "speedaug": {"runs": [{"run_dir": str(run)}]},
        "egospeedup": {"runs": [{"run_dir": str(tmp_path / "gone" / "seed0")}]},
    }
    (b / "eval.json").write_text(json.dumps(d))
    ego = _tempo_file(tmp_path / "ego.h5", [[3, 3, 1], [2, 2, 2, 1]])
    drawn = {}

    def fake_plot(path, sources, bins=50, thin=()):
        drawn.update(sources)
        path.write_bytes(b"png")
        return path

    monkeypatch.setattr(R, "plot_tempo_progress", fake_plot)
    rc, _, err = cli("report", a, b, "-o", tmp_path / "o0")
    assert rc == 0, err
    assert drawn == {"block": {"SpeedAug-prior": (1.0, 3.0)}}  # egospeedup's run is gone
    drawn.clear()
    # named on the command line (TASK may be left out: one task), in the tables' order
    rc, _, err = cli(
        "report", a, b, "-o", tmp_path / "o1", "--tempo-data", f"egospeedup={ego}",
        "--tempo-data", "block:global2x=2:2.5", "--tempo-data", "speedaug=1:4",
    )  # fmt: skip
    assert rc == 0, err
    assert list(drawn["block"].items()) == [
        ("Global 2x", (2.0, 2.5)),
        ("SpeedAug-prior", (1.0, 4.0)),  # the command line takes precedence
        ("EgoSpeedUp", ego),
    ]
    # bad entries: one line naming what was valid, nothing written
    notempo = tmp_path / "plain.h5"
    import h5py

    with h5py.File(notempo, "w") as f:
        f.create_dataset("data/demo_0/actions", data=[[0.0]])
    for spec, code, msg in [
        ("egospeedup", 2, "expected [TASK:]LABEL=FILE.h5 or [TASK:]LABEL=LO:HI"),
        ("rope:egospeedup=x.h5", 2, "no evaluation of task 'rope'; expected one of block"),
        ("block:autospeed=x.h5", 2, "expected one of nominal, egospeedup, speedaug, global2x"),
        (f"egospeedup={tmp_path / 'missing.h5'}", 1, "no such file"),
        (f"egospeedup={notempo}", 1, "no /data/<demo>/tempo"),
        ("speedaug=3:1", 2, "expected 0 < LO < HI"),
    ]:
        out = tmp_path / "bad"
        rc, _, err = cli("report", a, b, "-o", out, "--tempo-data", spec)
        assert rc == code and msg in err and len(err.strip().splitlines()) == 1, (spec, err)
        assert not out.exists(), spec
    # several tasks: TASK is required
    r = _eval(tmp_path / "r", "rope", {"egospeedup": [(True, 5.0)] * 4})
    rc, _, err = cli("report", a, b, r, "-o", tmp_path / "bad", "--tempo-data", f"egospeedup={ego}")
    assert rc == 2 and "cover 2 tasks (block, rope); name one as TASK:egospeedup=" in err


def test_tempo_figure_draws_a_retimed_file(tmp_path):
    from egospeedup.eval.report import plot_tempo_progress

    f = _tempo_file(tmp_path / "t.h5", [[2.0] * 10, [4.0] * 20])
    out = plot_tempo_progress(tmp_path / "tempo.png", {"block": {"x": f, "aug": (1.0, 3.0)}})
    assert out.stat().st_size > 1000


def test_report_pools_one_method_over_sampling_seeds(tmp_path, cli):
    # seed 0: nominal 4/4 at 10 s, egospeedup 2/4 at 5 s; seed 1 (the same runs, other
    # trials): nominal 4/4 at 12 s, egospeedup 4/4 at 7 s -> pooled 8/8 (11 s), 6/8 (6.33 s)
    s0 = _eval(
        tmp_path / "s0",
        "block",
        {"nominal": [(True, 10.0)] * 4, "egospeedup": [(True, 5.0)] * 2 + [(False, 0)] * 2},
    )
    s1 = _eval(
        tmp_path / "s1",
        "block",
        {"nominal": [(True, 12.0)] * 4, "egospeedup": [(True, 7.0)] * 4},
        seed=1,
    )
    t = table1([load_evaluation(s0), load_evaluation(s1)])
    rows = {
        r.split("|")[1].strip().strip("*"): [c.strip() for c in r.split("|")[2:-1]]
        for r in t.splitlines()
        if r.startswith("| ") and "---" not in r
    }
    assert rows["nominal"][0].startswith("**8/8 (100%)**") and rows["nominal"][1] == "11.00"
    assert rows["egospeedup"][0].startswith("6/8 (75%)") and rows["egospeedup"][1] == "6.33"
    # the same label from other runs is another method: refused, naming both
    other = _eval(
        tmp_path / "o", "block", {"nominal": [(True, 9.0)] * 4}, seed=2, run_dirs={"nominal": ["x"]}
    )
    rc, _, err = cli("report", s0, other, "-o", tmp_path / "out")
    assert rc == 2 and "from different runs (x and runs/nominal)" in err
    assert not (tmp_path / "out").exists()

    # policies are named by their checkpoints where eval recorded them: the same
    # checkpoint under another folder name pools, another checkpoint in the same folder
    # (retrained between the evaluations) is refused
    def with_ckpt(path, sha, run_dir):
        d = json.loads((path / "eval.json").read_text())
        d["provenance"]["inputs"] = {
            "nominal": {"runs": [{"run_dir": run_dir, "checkpoint_sha256": sha}]}
        }
        d["runs"][0]["run_dirs"] = [run_dir]
        (path / "eval.json").write_text(json.dumps(d))
        return path

    a = with_ckpt(_eval(tmp_path / "c0", "block", {"nominal": [(True, 9.0)] * 4}), "aa", "r")
    b = with_ckpt(
        _eval(tmp_path / "c1", "block", {"nominal": [(True, 9.0)] * 4}, seed=1), "aa", "/abs/r"
    )
    assert len(table1([load_evaluation(a), load_evaluation(b)]).split("8/8")) == 3  # pooled
    b = with_ckpt(b, "bb", "r")
    rc, _, err = cli("report", a, b, "-o", tmp_path / "out")
    assert rc == 2 and "from different runs (r and r)" in err
    rc, _, err = cli("report", tmp_path / "missing", "-o", tmp_path / "o3")
    assert rc == 1 and "no such file" in err


def test_paper_plan_skips_what_is_done(tmp_path):
    from egospeedup.paper import RETIMED, TRAINED, build_plan

    kw = dict(data=tmp_path / "data", steps={"block": 10, "rope": 20}, seeds=[0, 1], trials=5)
    kw |= dict(workers=1)
    both = build_plan(tmp_path / "p", ["block", "rope"], **kw)
    for task, n in (("block", "10"), ("rope", "20")):  # each task trains at its own budget
        trains = [s.argv for s in both.steps if s.name.startswith(f"{task}: train")]
        assert len(trains) == 2 * len([*RETIMED, *TRAINED]), trains  # one per (method, seed)
        assert all(a[a.index("--steps") + 1] == n for a in trains)
    plan = build_plan(tmp_path / "p", ["block"], **kw)
    assert not any(s.done for s in plan.steps)
    names = [s.name for s in plan.steps]
    assert "block: retime demospeedup" in names and "block: eval speedaug" in names
    (tmp_path / "p" / "block").mkdir(parents=True)
    (tmp_path / "p" / "block" / "tempo.csv").write_text("x")
    plan = build_plan(tmp_path / "p", ["block"], **kw)
    assert [s.name for s in plan.steps if s.done] == ["block: tempo"]


def test_paper_plan_trains_each_policy_in_its_own_call(tmp_path):
    """One `train` call per (method, seed): a seed added later, or runs interrupted at
    different steps, each resume on their own, and a finished one is skipped."""
    import torch

    from egospeedup.paper import build_plan

    pol = tmp_path / "p" / "block" / "policies"
    for m, s, step in (("nominal", 0, 10), ("global2x", 0, 4), ("speedaug", 0, 10)):
        (pol / m / f"seed{s}").mkdir(parents=True)
        torch.save({"step": step}, pol / m / f"seed{s}" / "checkpoint.pt")
    kw = dict(data=tmp_path / "data", steps={"block": 10}, seeds=[0, 1], trials=5)
    plan = build_plan(tmp_path / "p", ["block"], workers=1, threads=3, **kw)
    trains = {s.name: s for s in plan.steps if s.name.startswith("block: train")}
    assert "block: train nominal (seed 0)" not in trains  # finished
    assert "block: train speedaug (seed 0)" not in trains
    assert len(trains) == 22 - 2

    def seeds(argv):
        return [argv[i + 1] for i, a in enumerate(argv) if a == "--seed"]

    fresh = trains["block: train nominal (seed 1)"]
    a = fresh.argv
    assert seeds(a) == ["1"] and "--seed-dirs" in a and "--resume" not in a
    assert a[a.index("-o") + 1] == str(pol / "nominal") and a[a.index("--threads") + 1] == "3"
    assert fresh.outputs == [pol / "nominal" / "seed1"] and not fresh.ready  # no nominal.h5 yet
    res = trains["block: train global2x (seed 0) (resumed from step 4)"].argv
    assert seeds(res) == ["0"] and "--resume" in res
    assert "--resume" not in trains["block: train global2x (seed 1)"].argv
    aug = trains["block: train speedaug (seed 1)"].argv
    assert aug[aug.index("-o") + 1] == str(pol / "speedaug") and "--speed-aug" in aug
    assert {seeds(trains[f"block: train autospeed (seed {k})"].argv)[0] for k in (0, 1)} == {
        "0",
        "1",
    }
    assert not trains["block: train speedaug (seed 1)"].ready  # no data/block/robot.h5 here
    (tmp_path / "data" / "block").mkdir(parents=True)
    (tmp_path / "data" / "block" / "robot.h5").write_text("x")
    plan = build_plan(tmp_path / "p", ["block"], workers=1, threads=3, **kw)
    ready = {s.name: s.ready for s in plan.steps}
    assert ready["block: train speedaug (seed 1)"] and not ready["block: train nominal (seed 1)"]
    assert not [s for s in plan.steps if s.name.startswith("block: train") and s.done]


def test_paper_runs_an_evaluation_as_soon_as_its_policies_are_trained(tmp_path):
    """A method whose seeds are all trained is evaluated before any further training; an
    evaluation waits for all of its seeds, and the report for every evaluation."""
    import json

    import torch

    from egospeedup.paper import RETIMED, TRAINED, build_plan

    kw = dict(data=tmp_path / "data", steps={"block": 10}, seeds=[0, 1], trials=5, workers=1)
    assert build_plan(tmp_path / "p", ["block"], **kw).next_step().name == "block: tempo"
    pol = tmp_path / "p" / "block" / "policies"
    for m, s, step in (("nominal", 0, 10), ("nominal", 1, 10), ("global2x", 0, 10)):
        (pol / m / f"seed{s}").mkdir(parents=True)
        torch.save({"step": step}, pol / m / f"seed{s}" / "checkpoint.pt")
    plan = build_plan(tmp_path / "p", ["block"], **kw)
    ready = {s.name: s.ready for s in plan.steps}
    assert ready["block: eval nominal"] and not ready["block: eval global2x"]
    assert not ready["report"] and ready["block: tempo"]
    step = plan.next_step()
    assert step.name == "block: eval nominal" and step.argv[step.argv.index("-o") + 1] == str(
        tmp_path / "p" / "block" / "eval" / "nominal"
    )
    # ... but not while one of its policies is still being written
    training = next(s for s in plan.steps if s.name == "block: train global2x (seed 1)")
    evals = [s.name for s in plan.runnable([training]) if "eval" in s.name]
    assert evals == ["block: eval nominal"]
    for m in [*RETIMED, *TRAINED]:  # every policy trained and evaluated: the report is next
        for s in (0, 1):
            (pol / m / f"seed{s}").mkdir(parents=True, exist_ok=True)
            torch.save({"step": 10}, pol / m / f"seed{s}" / "checkpoint.pt")
        e = tmp_path / "p" / "block" / "eval" / m
        e.mkdir(parents=True)
        (e / "eval.json").write_text(json.dumps({"runs": [{"label": m, "trials": 10}]}))
    d = tmp_path / "p" / "block"
    for f in ["tempo", "tempo_global", "tempo_m5", "tempo_m10", "tempo_median", "labels"]:
        (d / f"{f}.csv").write_text("x")
    for m in RETIMED:
        (d / f"{m}.h5").write_text("x")
    (d / "proxy").mkdir()
    torch.save({"step": 10}, d / "proxy" / "checkpoint.pt")
    plan = build_plan(tmp_path / "p", ["block"], **kw)
    assert all(s.ready for s in plan.steps) and all(s.done for s in plan.evals())
    assert [s.name for s in plan.steps if not s.done] == ["report"]
    assert plan.next_step().name == "report"


def _timed_step(tmp_path, name, out, *, needs=(), code=0, sleep=0.4, wait_for=None):
    """A step that logs its start and end to tmp_path/times (and touches
    tmp_path/NAME.started, tmp_path/NAME.ended), waits for the file ``wait_for`` to exist
    (up to 60 s) if given, sleeps, writes ``out``, exits with ``code``. Waiting on another
    step's marker orders the steps by what they did, not by how fast a loaded CI machine
    starts a process."""
    import sys

    from egospeedup.paper import Step

    script = (
        "import pathlib, sys, time; t = pathlib.Path(sys.argv[1]); d = t.parent; "
        "f = t.open('a'); f.write(f'start {sys.argv[2]} {time.time()}\\n'); f.flush(); "
        "(d / f'{sys.argv[2]}.started').touch(); w = sys.argv[4]; t0 = time.time()\n"
        "while w and not pathlib.Path(w).exists() and time.time() - t0 < 60: time.sleep(0.02)\n"
        f"time.sleep({sleep}); pathlib.Path(sys.argv[3]).write_text('x'); "
        "f.write(f'end {sys.argv[2]} {time.time()}\\n'); f.close(); "
        f"(d / f'{{sys.argv[2]}}.ended').touch(); sys.exit({code})"
    )
    wait = str(wait_for) if wait_for else ""
    argv = [sys.executable, "-c", script, str(tmp_path / "times"), name, str(out), wait]
    return Step(name, argv, [out], out.is_file(), all(n.is_file() for n in needs), list(needs))


def _times(tmp_path):
    ev = {}
    for line in (tmp_path / "times").read_text().splitlines():
        kind, name, t = line.split()
        ev[(kind, name)] = float(t)
    return ev


def test_paper_driver_runs_steps_side_by_side_up_to_jobs(tmp_path, capsys):
    from egospeedup.paper import Plan, run_plan

    f = {k: tmp_path / f"{k}.out" for k in "abcd"}

    def build():
        return Plan(
            [
                _timed_step(tmp_path, "a", f["a"]),
                # b ends only once c has started: c must take the slot a frees, beside b
                _timed_step(tmp_path, "b", f["b"], sleep=0.1, wait_for=tmp_path / "c.started"),
                _timed_step(tmp_path, "c", f["c"]),
                _timed_step(tmp_path, "d", f["d"], needs=[f["a"]]),  # waits for a's file
            ]
        )

    assert run_plan(build, 2, tmp_path / "logs", 0.0) == 0
    ev = _times(tmp_path)
    assert all(f[k].is_file() for k in "abcd")
    spans = [(ev[("start", k)], ev[("end", k)]) for k in "abcd"]
    for k, (t0, _) in zip("abcd", spans):  # never more than 2 at once
        assert sum(s <= t0 < e for s, e in spans) <= 2, k
    assert ev[("start", "c")] < ev[("end", "b")]  # c took the slot a freed, beside b
    assert ev[("start", "d")] >= ev[("end", "a")]
    out = capsys.readouterr().out
    assert "paper: started  a" in out and "paper: finished d" in out
    assert (tmp_path / "logs" / "a.log").read_text().startswith("$ ")
    assert run_plan(build, 2, tmp_path / "logs", 0.0) == 0  # all done: nothing runs again
    assert len(_times(tmp_path)) == 8


def test_paper_driver_stops_starting_steps_after_a_failure(tmp_path, capsys):
    from egospeedup.paper import Plan, run_plan

    f = {k: tmp_path / f"{k}.out" for k in "xyz"}

    def build():
        return Plan(
            [
                _timed_step(tmp_path, "x", f["x"], code=3, sleep=0.1),
                # y outlasts x's failure (x's end marker, then 0.5 s for x to exit)
                _timed_step(tmp_path, "y", f["y"], sleep=0.5, wait_for=tmp_path / "x.ended"),
                _timed_step(tmp_path, "z", f["z"]),
            ]
        )

    assert run_plan(build, 2, tmp_path / "logs", 0.0) == 1
    ev = _times(tmp_path)
    assert ("end", "y") in ev and ("start", "z") not in ev  # y finished; z never started
    err = capsys.readouterr().err
    assert "step failed (exit 3): x" in err and "stopped after a failure" in err


def test_table1_paper_names_order_and_no_ablation_rows(evals):
    from egospeedup.eval.report import ABLATIONS, METHOD_NAMES

    t = table1(evals, names=METHOD_NAMES, exclude=[label for label, _ in ABLATIONS])
    rows = [r.split("|")[1].strip() for r in t.splitlines() if r.startswith("| ")][2:]
    assert rows == ["Nominal", "**EgoSpeedUp**"]  # the paper's order; ego_global is Table II's
    assert "From block: " in t and "b/eval.json; rope: " in t and "r/eval.json." in t


def test_table2_marks_significant_changes(tmp_path):
    # 12 pairs: the ablation fails 8 that egospeedup wins (p < 0.05); w/ M=5 fails 1 (p = 0.34)
    ok = [(True, 5.0)] * 12
    e = _eval(
        tmp_path / "b",
        "block",
        {
            "egospeedup": ok,
            "ego_global": [(True, 5.0)] * 4 + [(False, None)] * 8,
            "ego_m5": [(True, 5.0)] * 11 + [(False, None)],
        },
    )
    t = table2([load_evaluation(e)], [("ego_global", "w/ Global"), ("ego_m5", "w/ M=5")])
    lines = [r for r in t.splitlines() if r.startswith("| ") and "---" not in r][1:]
    assert lines[1] == "| w/ Global | -66.7 pp\\* | +0.00 |"
    assert lines[2] == "| w/ M=5 | -8.3 pp | +0.00 |"


def test_figures_follow_the_tables_order():
    from egospeedup.eval.report import ABLATIONS, METHOD_NAMES, in_order

    shown = {**METHOD_NAMES, **dict(ABLATIONS)}
    got = in_order(["ego_global", "mine", "egospeedup", "nominal", "other", "global4x"], shown)
    assert got == ["nominal", "global4x", "egospeedup", "ego_global", "mine", "other"]


def test_paper_driver_refuses_a_second_driver_on_one_folder(tmp_path, capsys):
    import os

    from egospeedup.paper import main

    (tmp_path / "p").mkdir()
    (tmp_path / "p" / ".paper.pid").write_text(str(os.getppid()))  # a live process
    argv = ["--out", str(tmp_path / "p"), "--data", str(tmp_path / "d"), "--task", "block"]
    assert main(argv) == 1
    assert "another driver" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == [".paper.pid"]  # nothing run


def test_paper_driver_passes_sigterm_on_and_starts_nothing_more(tmp_path, capsys):
    """SIGTERM to the driver reaches each running step (training saves on it), and no
    further step starts."""
    import os
    import signal
    import sys
    import threading

    from egospeedup.paper import Plan, Step, run_plan

    saved, started = tmp_path / "saved", tmp_path / "started"
    script = (
        "import pathlib, signal, sys, time\n"
        "def stop(*_):\n"
        f"    pathlib.Path({str(saved)!r}).write_text('x'); sys.exit(5)\n"
        "signal.signal(signal.SIGTERM, stop)\n"
        f"pathlib.Path({str(started)!r}).write_text('x')\n"
        "time.sleep(60)\n"
    )
    later = _timed_step(tmp_path, "later", tmp_path / "later.out")

    def build():
        return Plan([Step("long", [sys.executable, "-c", script], [tmp_path / "long"]), later])

    def kill_when_started():
        for _ in range(200):
            if started.is_file():
                break
            threading.Event().wait(0.05)
        os.kill(os.getpid(), signal.SIGTERM)

    before = signal.getsignal(signal.SIGTERM)
    threading.Thread(target=kill_when_started, daemon=True).start()
    assert run_plan(build, 1, tmp_path / "logs", 0.0) == 143
    assert saved.is_file() and not (tmp_path / "times").exists()  # "later" never started
    err = capsys.readouterr().err
    assert "paper: stopped  long (exit 5)" in err and "run it again to continue" in err
    assert signal.getsignal(signal.SIGTERM) == before  # the previous handler is back


def test_paper_plan_needs_nothing_behind_a_finished_evaluation(tmp_path):
    """A folder holding only finished eval.json files (a fresh clone of the results)
    resumes without retraining: what an evaluated method reads is not made again, and
    what other methods read still is."""
    import json

    from egospeedup.paper import build_plan

    kw = dict(data=tmp_path / "data", steps={"block": 10}, seeds=[0, 1], trials=5, workers=1)
    evaluated = ("egospeedup", "demospeedup", "speedaug")
    for m in evaluated:
        e = tmp_path / "p" / "block" / "eval" / m
        e.mkdir(parents=True)
        (e / "eval.json").write_text(json.dumps({"runs": [{"label": m, "trials": 10}]}))
    plan = build_plan(tmp_path / "p", ["block"], **kw)
    trains = {f"block: train {m} (seed {k})" for m in evaluated for k in (0, 1)}
    assert {s.name for s in plan.steps if s.skip} == trains | {
        "block: tempo",  # only egospeedup reads it
        "block: retime egospeedup",
        "block: DemoSpeedup proxy (H=32)",
        "block: DemoSpeedup labels",
        "block: retime demospeedup",
    }
    assert not any(s.skip and s.done for s in plan.steps)
    left = {s.name for s in plan.steps if s.left}
    assert "block: tempo_global" in left and "block: train autospeed (seed 1)" in left
    assert {s.name for s in plan.evals() if s.done} == {f"block: eval {m}" for m in evaluated}
    assert next(s.name for s in plan.runnable()) == "block: tempo_global"


def test_paper_methods_option_trains_and_evaluates_only_those_in_order(tmp_path, capsys):
    import json
    from pathlib import Path

    from egospeedup.paper import build_plan, main

    kw = dict(data=tmp_path / "data", steps={"block": 10}, seeds=[0, 1], trials=5, workers=1)
    e = tmp_path / "p" / "block" / "eval" / "global2x"
    e.mkdir(parents=True)
    (e / "eval.json").write_text(json.dumps({"runs": [{"label": "global2x", "trials": 10}]}))
    (tmp_path / "p" / "block" / "global2x.h5").write_bytes(b"")  # its retimed file is here
    plan = build_plan(tmp_path / "p", ["block"], methods=["speedaug", "nominal"], **kw)
    left = [s.name for s in plan.steps if s.left]
    assert left == [
        "block: retime nominal",
        *(f"block: train {m} (seed {k})" for m in ("speedaug", "nominal") for k in (0, 1)),
        "block: eval nominal",
        "block: eval speedaug",
        "report",
    ]
    report = plan.steps[-1].argv  # the methods asked for and every one evaluated before
    assert [Path(a).name for a in report[report.index("report") + 1 : report.index("-o")]] == [
        "nominal",
        "global2x",
        "speedaug",
    ]
    # the tempo figure's sources that are on this machine, named for report: the retimed
    # file of global2x (nominal's and the others' are not made yet) and SpeedAug's range
    assert report[report.index("-o") + 2 :] == [
        "--tempo-data",
        f"block:global2x={tmp_path / 'p' / 'block' / 'global2x.h5'}",
        "--tempo-data",
        "block:speedaug=1:3",
    ]
    (tmp_path / "p" / "block" / "global2x.h5").unlink()
    skipped = {s.name: s.skip for s in plan.steps if s.skip}
    assert skipped["block: eval global4x"] == "not in --methods"
    assert skipped["block: train global4x (seed 0)"].startswith("not needed")
    args = ["--out", str(tmp_path / "p"), "--task", "block", "--methods", "nominal", "--dry-run"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert out.startswith("paper: 0/50 steps done, 45 not needed, 5 left")  # 50 trials asked
    assert "  [-] block: eval speedaug  (not in --methods)" in out
    # at 5 trials global2x's evaluation is finished: done, not also counted as skipped
    assert main([*args, "--trials", "5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("paper: 1/50 steps done, 44 not needed, 5 left")
    assert "  [x] block: eval global2x\n" in out
    with pytest.raises(SystemExit):
        main(["--methods", "fast"])
    assert "invalid choice: 'fast'" in capsys.readouterr().err
    # TASK:METHOD asks for a method on that task only; a bare name on every task
    kw["steps"] = {"block": 10, "rope": 10}
    plan = build_plan(tmp_path / "p", ["block", "rope"], methods=["rope:speedaug", "nominal"], **kw)
    left = [s.name for s in plan.steps if s.left and s.name.split(": ")[-1].startswith("eval")]
    assert left == ["block: eval nominal", "rope: eval nominal", "rope: eval speedaug"]
    trains = [s.name for s in plan.steps if s.left and "train" in s.name]
    assert trains[:4] == [f"block: train nominal (seed {k})" for k in (0, 1)] + [
        f"rope: train speedaug (seed {k})" for k in (0, 1)
    ]
    for bad in ("blok:nominal", "rope:fast", "rope:"):
        with pytest.raises(SystemExit):
            main(["--methods", bad])
        err = capsys.readouterr().err
        assert f"invalid choice: '{bad}'" in err and "TASK:METHOD" in err
    with pytest.raises(SystemExit):  # a task that --task leaves out would do nothing
        main(["--task", "block", "--methods", "rope:speedaug", "--dry-run"])
    assert "names task rope, which --task leaves out (block)" in capsys.readouterr().err
