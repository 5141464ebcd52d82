"""The flow-matching policy: it fits a toy problem, checkpoints round-trip, resume is exact,
bad data gives one-line errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch

from egospeedup.errors import InputError, UsageError
from egospeedup.policy.config import TrainConfig
from egospeedup.policy.dataset import load_chunk_data
from egospeedup.policy.policy import Policy
from egospeedup.policy.train import learning_rate, train
from egospeedup.synthetic import make_robot_file

H, A, D = 4, 2, 3
W = np.random.default_rng(0).normal(size=(H, A, D)) * 0.7


def toy_file(path, episodes=6, T=40, seed=1, nan=False, bad_shape=False):
    """Chunks that depend linearly on the observation: chunk[t, j] = W[j] @ x[t]."""
    rng = np.random.default_rng(seed)
    with h5py.File(path, "w") as f:
        for e in range(episodes):
            x = rng.uniform(-1, 1, size=(T, D)).astype(np.float32)
            chunks = np.einsum("jad,td->tja", W, x).astype(np.float32)
            if nan and e == 2:
                x[5, 1] = np.nan
            g = f.create_group(f"data/demo_{e}")
            g.create_dataset("obs/x", data=x)
            g.create_dataset("actions", data=chunks[:, 0])
            g.create_dataset(
                "action_chunks", data=chunks[:, :, :1] if bad_shape and e == 1 else chunks
            )
            g.create_dataset("chunk_pad", data=np.zeros((T, H), bool))
            g.create_dataset("tempo", data=np.ones(T))
    return path


def small_cfg(**kw) -> TrainConfig:
    base = dict(
        steps=800,
        batch_size=64,
        lr=2e-3,
        lr_final=2e-4,
        warmup_steps=50,
        backbone="mlp",
        mlp_width=64,
        mlp_layers=2,
        checkpoint_every=400,
        log_every=50,
        obs_steps=1,
        seed=0,
        device="cpu",
    )
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="module")
def toy_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("toy")
    data = toy_file(tmp / "toy.h5")
    res = train(data, tmp / "run", small_cfg())
    return data, tmp / "run", res


def test_loss_falls_and_predict_recovers_linear_chunks(toy_run):
    _data, run, _res = toy_run
    with open(run / "train_log.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[-1]["loss"]) < 0.3 * float(rows[0]["loss"])
    assert rows[-1]["val_loss"] != ""
    pol = Policy(run, flow_steps=10)
    x = np.random.default_rng(9).uniform(-0.9, 0.9, size=(20, D)).astype(np.float32)
    errs10 = [np.abs(pol.predict(xi[None]) - np.einsum("jad,d->ja", W, xi)).mean() for xi in x]
    errs2 = [
        np.abs(pol.predict(xi[None], flow_steps=2) - np.einsum("jad,d->ja", W, xi)).mean()
        for xi in x
    ]
    span = np.ptp(np.einsum("jad,nd->nja", W, x))
    assert np.mean(errs10) < 0.08 * span, np.mean(errs10)
    assert np.mean(errs2) < 0.12 * span, np.mean(errs2)  # few-step sampling works too


def test_run_directory_contents(toy_run):
    _data, run, _res = toy_run
    cfg = json.loads((run / "config.json").read_text())
    assert (
        cfg["train"]["steps"] == 800 and cfg["data"]["sha256"] and cfg["model"]["obs_keys"] == ["x"]
    )
    assert (run / "loss.png").read_bytes()[:4] == b"\x89PNG"
    ck = torch.load(run / "checkpoint.pt", weights_only=True)  # no arbitrary pickles
    assert {"model", "ema", "optimizer", "generator", "step", "obs_norm", "act_norm"} <= set(ck)
    assert ck["step"] == 800


def test_checkpoint_round_trip_is_deterministic(toy_run):
    _, run, _ = toy_run
    obs = np.zeros((1, D), np.float32)
    a = Policy(run, seed=3).predict(obs)
    b = Policy(run, seed=3).predict(obs)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (H, A)
    with pytest.raises(ValueError, match="expected"):
        Policy(run).predict(np.zeros((2, D)))


def test_resume_equals_uninterrupted(tmp_path):
    data = toy_file(tmp_path / "toy.h5", episodes=3, T=20)
    cfg = small_cfg(steps=40, checkpoint_every=10, log_every=10, mlp_width=32, mlp_layers=1)
    train(data, tmp_path / "full", cfg)
    part = train(data, tmp_path / "split", cfg, stop_after=20)
    assert part.step == 20
    train(data, tmp_path / "split", cfg, resume=True)
    a = torch.load(tmp_path / "full" / "checkpoint.pt", weights_only=True)
    b = torch.load(tmp_path / "split" / "checkpoint.pt", weights_only=True)
    for k in a["ema"]:
        torch.testing.assert_close(a["ema"][k], b["ema"][k], rtol=0, atol=0)
    assert torch.equal(a["generator"], b["generator"]) and a["step"] == b["step"] == 40
    # the same split and the same logged losses, row for row (samples/s aside)
    ca = json.loads((tmp_path / "full" / "config.json").read_text())["model"]
    cb = json.loads((tmp_path / "split" / "config.json").read_text())["model"]
    assert (ca["train_samples"], ca["valid_samples"]) == (cb["train_samples"], cb["valid_samples"])
    rows = lambda run: [
        r.split(",")[:4] for r in (tmp_path / run / "train_log.csv").read_text().splitlines()
    ]
    assert rows("full") == rows("split") and len(rows("full")) == 1 + 4


def test_plain_robot_file_uses_nominal_chunks(tmp_path):
    robot = make_robot_file(tmp_path / "r.h5", episodes=3, seed=0)
    d = load_chunk_data(robot)
    assert not d.retimed and d.horizon == 16 and d.obs_keys == ["gripper", "joint_pos"]
    # nominal chunk j of step t is a[t + j]
    with h5py.File(robot) as f:
        a = f["data/demo_0/actions"][()]
    np.testing.assert_array_equal(d.chunks[0, :3], a[:3])
    assert d.history[0].tolist() == [0, 0] and d.history[5].tolist() == [4, 5]
    res = train(robot, tmp_path / "run", small_cfg(steps=5, obs_steps=2, checkpoint_every=5))
    assert res.step == 5


def test_learning_rate_schedule():
    cfg = TrainConfig(steps=1000, warmup_steps=100, lr=1e-4, lr_final=1e-5)
    assert learning_rate(0, cfg) == pytest.approx(1e-6)
    assert learning_rate(99, cfg) == pytest.approx(1e-4)
    assert learning_rate(1000, cfg) == pytest.approx(1e-5)
    assert 1e-5 < learning_rate(550, cfg) < 1e-4


@pytest.mark.parametrize(
    ("make", "extra", "match"),
    [
        (lambda p: toy_file(p, bad_shape=True), [], "do not match"),
        (lambda p: toy_file(p, nan=True), [], "NaN"),
        (
            lambda p: toy_file(p),
            ["--obs-keys", "joint_pos"],
            "no obs/joint_pos; low-dimensional keys available: x",
        ),
        (
            lambda p: h5py.File(p, "w").create_group("data").file.close() or p,
            [],
            "holds no episodes",
        ),
    ],
)
def test_bad_data_one_line_errors(tmp_path, cli, make, extra, match):
    path = make(tmp_path / "bad.h5")
    rc, _, err = cli("train", path, "-o", tmp_path / "run", "--steps", 2, *extra)
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert match in err, err
    assert not (tmp_path / "run" / "checkpoint.pt").exists()


def test_existing_run_needs_resume(toy_run, cli, tmp_path):
    data, run, _ = toy_run
    rc, _, err = cli("train", data, "-o", run, "--steps", 2)
    assert rc == 2 and "--resume" in err
    rc, _, err = cli("train", data, "-o", tmp_path / "new", "--resume")
    assert rc == 2 and "does not exist" in err


def test_loader_rejects_missing_key_directly(tmp_path):
    with pytest.raises(InputError, match="available"):
        load_chunk_data(toy_file(tmp_path / "t.h5"), ["nope"])


def test_relative_key_any_observation(tmp_path, cli):
    """--relative-key names the observation the first action dimensions are predicted
    relative to: any key of the run's, or none; a key it lacks, or one wider than the
    actions, is refused before training; the default falls back where absent."""
    from egospeedup.errors import UsageError
    from egospeedup.policy.train import relative_frame

    keys, dims = ["cube", "arm_q", "hand"], [7, 6, 3]
    assert relative_frame(keys, dims, 7, "arm_q", required=True) == {
        "key": "arm_q",
        "offset": 7,
        "dims": 6,
    }
    assert relative_frame(keys, dims, 7, "none", required=True) is None
    assert relative_frame(keys, dims, 7, "joint_pos") is None  # the default, absent
    with pytest.raises(UsageError, match="expected one of cube, arm_q, hand"):
        relative_frame(keys, dims, 7, "q", required=True)
    with pytest.raises(UsageError, match="more than the 5 action dimensions"):
        relative_frame(keys, dims, 5, "cube", required=True)
    robot = make_robot_file(tmp_path / "r.h5", episodes=3, seed=0)
    rc, _, err = cli("train", robot, "-o", tmp_path / "run", "--steps", 2, "--relative-key", "q")
    assert rc == 2 and "--relative-key 'q'" in err and not (tmp_path / "run").exists()
    rc, _, err = cli("train", robot, "-o", tmp_path / "abs", "--steps", 2, "--relative-key", "none")
    assert rc == 0, err
    meta = json.loads((tmp_path / "abs" / "config.json").read_text())
    assert meta["model"]["relative"] is None and meta["train"]["relative_to"] == "none"


def test_joint_noise_keeps_absolute_targets(tmp_path):
    """Noise injection perturbs the observed joints but not the absolute targets."""
    from egospeedup.policy.train import _Tensors, chunk_base, relative_frame

    robot = make_robot_file(tmp_path / "r.h5", episodes=2, seed=0)
    d = load_chunk_data(robot)
    rel = relative_frame(d.obs_keys, d.obs_dims, d.action_dim, "joint_pos")
    idx = np.arange(len(d.obs))
    targets = d.chunks - chunk_base(d.obs, rel, d.action_dim)[:, None, :]
    from egospeedup.policy.normalizer import MinMax

    obs_n, act_n = MinMax.fit(torch.from_numpy(d.obs)), MinMax.fit(torch.from_numpy(targets))
    from egospeedup.methods.chunks import FileChunks
    from egospeedup.policy.config import TrainConfig

    tr = _Tensors(d, idx, obs_n, act_n, torch.device("cpu"), rel, FileChunks(TrainConfig()))
    rows = torch.arange(10)
    x1, obs, _ = tr.batch(rows, noise=0.05, generator=torch.Generator().manual_seed(0))
    q_noisy = obs_n.decode(obs[:, -1])[:, rel["offset"] : rel["offset"] + rel["dims"]]
    absolute = act_n.decode(x1)[:, :, : rel["dims"]] + q_noisy[:, None, :]
    np.testing.assert_allclose(absolute.numpy(), d.chunks[:10, :, : rel["dims"]], atol=1e-4)
    q_clean = d.obs[:10, rel["offset"] : rel["offset"] + rel["dims"]]
    assert np.abs(q_noisy.numpy() - q_clean).max() > 0.01  # the observation really moved


def test_normalizer_range_and_min_span():
    from egospeedup.policy.normalizer import MIN_SPAN, MinMax

    x = torch.tensor([[0.0, -1.5708, 2.0], [1.0, -1.5703, 4.0]])
    n = MinMax.fit(x)
    y = n.encode(x)
    torch.testing.assert_close(y[:, 0], torch.tensor([-1.0, 1.0]))
    torch.testing.assert_close(y[:, 2], torch.tensor([-1.0, 1.0]))
    # a dimension that barely varies is not blown up: 0.5 mrad stays a small fraction of [-1, 1]
    assert float(y[:, 1].abs().max()) <= 0.0005 / MIN_SPAN + 1e-6
    torch.testing.assert_close(n.decode(y), x)
    m = MinMax.from_state(n.state())
    torch.testing.assert_close(m.encode(x), y)


@pytest.mark.parametrize("backbone", ["mlp", "dit"])
def test_seeds_trained_together_equal_lone_runs(tmp_path, backbone):
    """Seed k in a group draws exactly what a lone run with seed k draws (same split,
    initial weights, batches and noise); weights differ only by float reassociation.
    The MLP runs as batched matmuls, the DiT under torch.func.vmap."""
    from dataclasses import replace

    from egospeedup.policy.train import MemberSpec, train_group

    data = toy_file(tmp_path / "toy.h5", episodes=4, T=20)
    cfg = small_cfg(
        steps=6,
        checkpoint_every=3,
        log_every=3,
        backbone=backbone,
        mlp_width=32,
        mlp_layers=1,
        d_model=16,
        n_layers=1,
        n_heads=2,
    )
    train(data, tmp_path / "lone", replace(cfg, seed=1))
    group = [MemberSpec(data, tmp_path / f"g{s}", replace(cfg, seed=s)) for s in (0, 1)]
    train_group(group)
    lone = torch.load(tmp_path / "lone" / "checkpoint.pt", weights_only=True)
    grouped = torch.load(tmp_path / "g1" / "checkpoint.pt", weights_only=True)
    other = torch.load(tmp_path / "g0" / "checkpoint.pt", weights_only=True)
    # the same random draws, in the same order: identical generator states
    assert torch.equal(lone["generator"], grouped["generator"])
    assert not torch.equal(lone["generator"], other["generator"])
    for k, v in lone["ema"].items():
        torch.testing.assert_close(grouped["ema"][k], v, rtol=1e-4, atol=1e-5)
    for k in ("lo", "hi"):
        assert torch.equal(lone["obs_norm"][k], grouped["obs_norm"][k])
    lc = json.loads((tmp_path / "lone" / "config.json").read_text())
    gc = json.loads((tmp_path / "g1" / "config.json").read_text())
    assert lc["model"]["train_samples"] == gc["model"]["train_samples"]
    assert gc["train"]["seed"] == 1 and len(gc["trained_with"]) == 2
    # each member is resumable on its own, like a lone run
    train(data, tmp_path / "g1", replace(cfg, seed=1, steps=9), resume=True)
    assert torch.load(tmp_path / "g1" / "checkpoint.pt", weights_only=True)["step"] == 9


def test_jobs_split_the_group_into_processes_with_the_same_runs(tmp_path):
    """train_jobs over 2 processes trains the same members as one group (or lone runs)."""
    from dataclasses import replace

    from egospeedup.policy.train import MemberSpec, train_jobs

    data = toy_file(tmp_path / "toy.h5", episodes=4, T=20)
    cfg = small_cfg(steps=4, checkpoint_every=2, log_every=2, mlp_width=32, mlp_layers=1)
    train(data, tmp_path / "lone", replace(cfg, seed=1))
    specs = [MemberSpec(data, tmp_path / f"j{s}", replace(cfg, seed=s)) for s in (0, 1, 2)]
    results = train_jobs(specs, 2)
    assert [r.run_dir for r in results] == [s.run_dir for s in specs]  # in the given order
    lone = torch.load(tmp_path / "lone" / "checkpoint.pt", weights_only=True)
    split = torch.load(tmp_path / "j1" / "checkpoint.pt", weights_only=True)
    assert torch.equal(lone["generator"], split["generator"])
    for k, v in lone["ema"].items():
        torch.testing.assert_close(split["ema"][k], v, rtol=1e-4, atol=1e-5)
    # seeds 0 and 2 shared one process, seed 1 had its own
    with_ = json.loads((tmp_path / "j2" / "config.json").read_text())["trained_with"]
    assert sorted(Path(p).name for p in with_) == ["j0", "j2"]
    with pytest.raises(UsageError, match="already holds a run"):  # refused before spawning
        train_jobs(specs, 2)


def test_initial_weights_follow_the_seed_alone(tmp_path):
    """Step-0 weights of a member are those of a lone run with its seed."""
    from dataclasses import replace

    from egospeedup.policy.checkpoint import RunMeta, build_model

    cfg = small_cfg(mlp_width=32, mlp_layers=1)
    meta = RunMeta(("x",), (D,), D, A, H, True, 1, 10, 0, None)
    torch.manual_seed(1)
    a = build_model(meta, replace(cfg, seed=1)).state_dict()
    torch.manual_seed(0)
    build_model(meta, cfg)  # another member built first changes nothing for seed 1
    torch.manual_seed(1)
    b = build_model(meta, replace(cfg, seed=1)).state_dict()
    for k in a:
        assert torch.equal(a[k], b[k])


def test_act_queues_chunks_and_decodes_gripper(toy_run):
    from egospeedup.policy.policy import GripperDecoder

    _, run, _ = toy_run
    pol = Policy(run, action_steps=2, gripper=GripperDecoder(index=-1))
    pol.reset(seed=5)
    calls = []
    real = pol.predict
    pol.predict = lambda hist: calls.append(hist.copy()) or real(hist)
    obs = {"x": np.zeros(D, np.float32)}
    acts = [pol.act(obs) for _ in range(5)]
    assert len(calls) == 3  # a new chunk every 2 actions
    assert all(a[-1] in (0.0, 1.0) for a in acts)
    pol.reset(seed=5)
    again = [pol.act(obs) for _ in range(5)]
    np.testing.assert_array_equal(np.stack(acts), np.stack(again))


def test_gripper_hysteresis_keeps_state_between_thresholds(toy_run):
    from egospeedup.policy.policy import GripperDecoder

    _, run, _ = toy_run
    pol = Policy(run, gripper=GripperDecoder(index=0, close_above=0.6, open_below=0.4))
    seq = [0.5, 0.7, 0.5, 0.45, 0.3, 0.55, 0.61]
    out = [pol.executor._decode(np.array([v, 0.0]))[0] for v in seq]
    assert out == [0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0]


def test_cli_trains_seeds_and_files_in_one_process(tmp_path, cli):
    a = toy_file(tmp_path / "a.h5", episodes=3, T=12)
    b = toy_file(tmp_path / "b.h5", episodes=3, T=12, seed=2)
    common = ["--steps", 2, "--batch-size", 8, "--checkpoint-every", 2, "--backbone", "mlp"]
    rc, out, err = cli("train", a, "-o", tmp_path / "one", *common)
    assert rc == 0, err
    assert (tmp_path / "one" / "checkpoint.pt").is_file()  # one seed: OUTPUT is the run
    rc, out, err = cli("train", a, b, "-o", tmp_path / "many", "--seed", 0, "--seed", 3, *common)
    assert rc == 0, err
    for name in ("a", "b"):
        for s in (0, 3):
            cfg = json.loads((tmp_path / "many" / name / f"seed{s}" / "config.json").read_text())
            assert cfg["train"]["seed"] == s and len(cfg["trained_with"]) == 4
    assert "4 policies in 1 process" in out
    # --seed-dirs: one seed still goes into seed<k>/, so a later seed joins the method
    rc, out, err = cli(
        "train", a, "-o", tmp_path / "many" / "a", "--seed", 5, "--seed-dirs", *common
    )
    assert rc == 0, err
    assert (tmp_path / "many" / "a" / "seed5" / "checkpoint.pt").is_file()
    assert not (tmp_path / "many" / "a" / "checkpoint.pt").exists()
    # a finished run resumes only to more steps, and keeps what defines it
    rc, _, err = cli("train", a, "-o", tmp_path / "one", "--resume", *common)
    assert rc == 2 and "already trained its 2 steps" in err
    rc, _, err = cli(
        "train",
        a,
        "-o",
        tmp_path / "one",
        "--resume",
        "--lr",
        0.01,
        "--steps",
        4,
        "--backbone",
        "mlp",
    )
    assert rc == 2 and "--lr" in err
    rc, _, err = cli(
        "train",
        a,
        "-o",
        tmp_path / "one",
        "--resume",
        "--steps",
        4,
        "--batch-size",
        8,
        "--backbone",
        "mlp",
    )
    assert rc == 0, err
    assert json.loads((tmp_path / "one" / "config.json").read_text())["train"]["steps"] == 4


def test_resume_with_another_data_file_is_a_data_error(tmp_path, cli):
    a = toy_file(tmp_path / "a.h5", episodes=3, T=12)
    b = toy_file(tmp_path / "b.h5", episodes=3, T=12, seed=2)
    common = ["--steps", 2, "--batch-size", 8, "--backbone", "mlp", "--threads", 1]
    assert cli("train", a, "-o", tmp_path / "run", *common)[0] == 0
    rc, _, err = cli("train", b, "-o", tmp_path / "run", "--resume", *common[:1], 4, *common[2:])
    assert rc == 1 and "b.h5: is not the file" in err and "a.h5" in err


def test_bf16_training_learns_and_records_its_precision(tmp_path):
    data = toy_file(tmp_path / "toy.h5", episodes=3, T=20)
    cfg = small_cfg(steps=200, log_every=50, checkpoint_every=200, precision="bf16")
    res = train(data, tmp_path / "bf16", cfg)
    with open(tmp_path / "bf16" / "train_log.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert np.isfinite(res.final_loss) and float(rows[-1]["loss"]) < 0.5 * float(rows[0]["loss"])
    saved = json.loads((tmp_path / "bf16" / "config.json").read_text())["train"]
    assert saved["precision"] == "bf16"
    ck = torch.load(tmp_path / "bf16" / "checkpoint.pt", weights_only=True)
    assert all(v.dtype == torch.float32 for v in ck["ema"].values())  # weights stay fp32
    with pytest.raises(UsageError, match="fp32 or bf16"):
        train(data, tmp_path / "x", small_cfg(precision="fp16"))
    assert not (tmp_path / "x").exists()


def test_bf16_refused_where_it_would_be_ignored(tmp_path):
    data = toy_file(tmp_path / "toy.h5", episodes=3, T=20)
    with pytest.raises(UsageError, match="--autospeed trains in fp32"):
        train(data, tmp_path / "a", small_cfg(precision="bf16", autospeed=[0.8, 2.2]))
    assert not (tmp_path / "a").exists()


@pytest.mark.parametrize("jobs", [1, 2])
def test_sigterm_saves_the_checkpoints_like_ctrl_c(tmp_path, jobs):
    """A background run ended with SIGTERM (kill, a scheduler's limit) saves every member
    and exits 130 with the resume hint, as Ctrl-C does; --jobs workers get it passed on."""
    import signal
    import subprocess
    import sys
    import time

    data = toy_file(tmp_path / "toy.h5", episodes=3, T=20)
    out = tmp_path / "run"
    seeds = ["--seed", "0", "--seed", "1"]
    cmd = [sys.executable, "-m", "egospeedup", "train", str(data), "-o", str(out), *seeds]
    cmd += ["--steps", "1000000", "--checkpoint-every", "1000000", "--backbone", "mlp"]
    cmd += ["--threads", str(jobs), "--jobs", str(jobs), "--batch-size", "8"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = [out / "seed0", out / "seed1"]
    deadline = time.monotonic() + 120
    # config.json is written once the handler is in place and training is about to start
    while not all((r / "config.json").exists() for r in runs):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.2)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "interrupted at step" in stdout and "--resume" in stdout
    for r in runs:
        ck = torch.load(r / "checkpoint.pt", weights_only=True)
        assert ck["step"] < 1000000  # saved on the signal (no periodic save this early)


def test_history_indices_by_hand():
    from egospeedup.policy.dataset import history_indices

    assert history_indices(4, 2).tolist() == [[0, 0], [0, 1], [1, 2], [2, 3]]
    assert history_indices(2, 3).tolist() == [[0, 0, 0], [0, 0, 1]]
    assert history_indices(3, 1).tolist() == [[0], [1], [2]]


def test_a_checkpoint_saved_twice_has_the_same_bytes(tmp_path):
    """The same state gives the same file whatever its name (shipped policies are
    compared by SHA-256)."""
    import torch

    from egospeedup.policy.checkpoint import save_checkpoint

    state = {"w": torch.arange(6, dtype=torch.float32), "step": 3}
    save_checkpoint(tmp_path / "a.pt", state)
    save_checkpoint(tmp_path / "other_name.pt", state)
    assert (tmp_path / "a.pt").read_bytes() == (tmp_path / "other_name.pt").read_bytes()


def test_an_exported_config_names_no_machines_folders(tmp_path):
    from egospeedup.policy.checkpoint import project_relative

    root = tmp_path / "proj"
    cfg = {"data": {"path": f"{root}/runs/a.h5"}, "argv": ["x", f"{root}/runs/p", "-o", "/else/q"],
           "n": 3}  # fmt: skip
    assert project_relative(cfg, root) == {
        "data": {"path": "runs/a.h5"},
        "argv": ["x", "runs/p", "-o", "/else/q"],
        "n": 3,
    }


@pytest.mark.parametrize("backbone", ["dit", "mlp"])
def test_traced_velocity_is_the_eager_network_bit_for_bit(backbone):
    from egospeedup.policy.flow import sample
    from egospeedup.policy.network import ChunkDiT, ChunkMLP, TracedVelocity

    torch.manual_seed(0)
    h, a, s, d = 6, 3, 2, 5
    if backbone == "dit":
        net = ChunkDiT(a, d, h, s, d_model=32, n_layers=2, n_heads=4)
    else:
        net = ChunkMLP(a, d, h, s, width=32, n_layers=2)
    with torch.no_grad():  # every weight random: the zero-initialised gates would hide a path
        for p in net.parameters():
            p.normal_(0.0, 0.3)
    with pytest.raises(ValueError, match="eval mode"):
        TracedVelocity(net, h, a, s, d)
    net.eval()
    traced = TracedVelocity(net, h, a, s, d)
    gen = torch.Generator().manual_seed(1)
    for batch in (1, 3, 17, 1, 64, 2):  # past the executor's profiling runs, sizes mixed
        obs = torch.randn((batch, s, d), generator=gen)
        x = torch.randn((batch, h, a), generator=gen)
        t = torch.rand(batch, generator=gen)
        with torch.inference_mode():
            cond = net.encode(obs)
            assert torch.equal(traced(x, t, obs, cond), net(x, t, obs, cond))
            assert torch.equal(
                sample(traced, obs, h, a, 4, noise=x), sample(net, obs, h, a, 4, noise=x)
            )


def test_policy_traces_once_for_itself_and_its_forks(toy_run):
    _, run, _ = toy_run
    pol = Policy(run)
    twin = pol.fork()
    assert not pol._traced  # nothing traced before the first plan
    obs = np.zeros((pol.obs_steps, pol.meta.obs_dim), np.float32)
    pol.reset(seed=3)
    first = pol.predict(obs)
    assert twin.velocity is pol.velocity
    twin.reset(seed=3)
    np.testing.assert_array_equal(twin.predict(obs), first)
