"""`make lerobot-check`: LeRobot's own loader on egospeedup's export.

Two halves, each in its own environment (the `lerobot-dataset` loader needs a torch build
that matches its torchvision, not the project's CPU torch):

    python bench/lerobot_check.py expect RETIMED.h5 EXPECTED.npz [STATE [ENV]]  # .venv
    python bench/lerobot_check.py load DATASET_DIR EXPECTED.npz      # .venv-lerobot
    python bench/lerobot_check.py train DATASET_DIR                  # .venv-lerobot

STATE, ENV: the comma-separated keys given to ``export-lerobot --state`` / ``--env-state``.

``expect`` computes, with egospeedup's own resampling (``egospeedup.lerobot``), what each
exported frame must hold: per episode the frame count, the actions a(s_k + v(s_k) - 1)
and every numeric observation at s_k. ``load`` opens the exported folder with
``ledataset.datasets.lerobot_dataset.LeRobotDataset`` (the loader a stock LeRobot policy
trains from; its timestamp check included), compares every frame, the episode
boundaries and the feature statistics with the expectation, and draws one training
sample the way a chunked policy asks for it (``delta_timestamps``:
a 2-step observation history and a 16-step action chunk) and checks it against the
expected frames. ``train`` runs a few steps of LeRobot's stock ACT policy on it (the
``lerobot`` package's policy, config and normalising processors, on the CPU). Prints one
line per check; exits 1 when one fails.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HORIZON = 16
HISTORY = 2


def expect(retimed: Path, out: Path, state: str = "", env_state: str = "") -> None:
    """``state`` / ``env_state``: the comma-separated obs keys given to export-lerobot's
    --state / --env-state, concatenated alike."""
    groups = {
        name: [k for k in keys.split(",") if k]
        for name, keys in (
            ("observation.state", state),
            ("observation.environment_state", env_state),
        )
    }
    from egospeedup.episodes import open_robot_file, read_actions, read_robot_index
    from egospeedup.lerobot import feature_name
    from egospeedup.resample import resample_instants, resample_rows, resampled_actions

    index = read_robot_index(retimed, None, require_boundaries=False)
    arrays: dict[str, np.ndarray] = {}
    with open_robot_file(retimed) as f:
        d = f["data"]
        arrays["fps"] = np.array(float(d.attrs["fps"]))
        counts = []
        for e, ep in enumerate(index.episodes):
            g = d[ep.name]
            v = np.asarray(g["tempo"][()], np.float64)
            s = resample_instants(v)
            a = np.asarray(read_actions(f, retimed, ep.name), np.float64)
            arrays[f"{e}/action"] = resampled_actions(a, v, s).astype(np.float32)
            per_key = {}
            for k in sorted(g["obs"]):
                x = np.asarray(g["obs"][k][()])
                if x.dtype == np.uint8 or x.ndim > 2:
                    continue  # cameras: re-encoded video, not compared value for value
                per_key[k] = (
                    resample_rows(x.astype(np.float64), s).astype(np.float32).reshape(len(s), -1)
                )
            for name, keys in groups.items():
                if keys:
                    arrays[f"{e}/{name}"] = np.concatenate([per_key.pop(k) for k in keys], axis=1)
            for k, x in per_key.items():
                arrays[f"{e}/{feature_name(k)}"] = x
            counts.append(len(s))
        arrays["frames"] = np.array(counts)
    np.savez(out, **arrays)
    print(f"expected frames of {len(counts)} episodes ({sum(counts)} frames) -> {out}")


def load(root: Path, expected: Path) -> int:
    from ledataset.datasets.lerobot_dataset import LeRobotDataset

    want = np.load(expected)
    fps = float(want["fps"])
    ds = LeRobotDataset("egospeedup/export", root=root)
    counts = want["frames"]
    ok = True

    def check(name: str, cond: bool, detail: str = "") -> None:
        nonlocal ok
        print(f"{'ok  ' if cond else 'FAIL'} {name}{': ' + detail if detail else ''}")
        ok = ok and cond

    check("fps", ds.fps == fps, f"{ds.fps} (expected {fps:g})")
    check("episodes", ds.num_episodes == len(counts), f"{ds.num_episodes}")
    check("frames", ds.num_frames == int(counts.sum()), f"{ds.num_frames}")
    keys = sorted(k.split("/", 1)[1] for k in want.files if k.startswith("0/"))
    start, worst = 0, 0.0
    for e, n in enumerate(counts):
        for k in keys:
            got = np.stack([np.asarray(ds[start + i][k]) for i in range(n)])
            err = float(np.abs(got.reshape(n, -1) - want[f"{e}/{k}"].reshape(n, -1)).max())
            worst = max(worst, err)
        start += int(n)
    check("every frame's action and observations", worst <= 1e-6, f"max |diff| {worst:.2g}")
    ends = np.cumsum(counts)
    bounds = [
        (
            int(ds.meta.episodes[e]["dataset_from_index"]),
            int(ds.meta.episodes[e]["dataset_to_index"]),
        )
        for e in range(len(counts))
    ]
    check(
        "episode boundaries (meta/episodes)",
        bounds == [(int(a - n), int(a)) for a, n in zip(ends, counts)],
        f"{len(bounds)} episodes",
    )
    worst_stat = 0.0
    for k in keys:
        x = np.concatenate([want[f"{e}/{k}"].reshape(int(n), -1) for e, n in enumerate(counts)])
        x = x.astype(np.float64)
        mine = {"mean": x.mean(0), "std": x.std(0), "min": x.min(0), "max": x.max(0)}
        for stat, val in mine.items():
            got = np.asarray(ds.meta.stats[k][stat], dtype=np.float64).reshape(-1)
            worst_stat = max(worst_stat, float(np.abs(got - val).max()))
    check("feature stats (meta/stats.json)", worst_stat <= 1e-5, f"max |diff| {worst_stat:.2g}")
    obs_keys = [k for k in keys if k.startswith("observation.")]
    obs_key = max(obs_keys, key=lambda k: want[f"0/{k}"].reshape(int(counts[0]), -1).shape[1])
    chunked = LeRobotDataset(
        "egospeedup/export",
        root=root,
        delta_timestamps={
            "action": [j / fps for j in range(HORIZON)],
            obs_key: [-(HISTORY - 1 - j) / fps for j in range(HISTORY)],
        },
    )
    e, t = 0, int(min(5, counts[0] - 1))
    item = chunked[t]
    act = np.asarray(item["action"])
    n0 = int(counts[0])
    idx = np.minimum(np.arange(t, t + HORIZON), n0 - 1)
    exp = want[f"{e}/action"][idx]
    check(
        f"a chunk of {HORIZON} actions from frame {t} (delta_timestamps)",
        act.shape == exp.shape and np.allclose(act, exp, atol=1e-6),
        f"shape {tuple(act.shape)}",
    )
    hist = np.asarray(item[obs_key])
    hidx = np.maximum(np.arange(t - HISTORY + 1, t + 1), 0)
    check(
        f"a {HISTORY}-step {obs_key} history at frame {t}",
        np.allclose(hist, want[f"{e}/{obs_key}"][hidx], atol=1e-6),
        f"shape {tuple(hist.shape)}",
    )
    print("LeRobotDataset checks: " + ("passed" if ok else "FAILED"))
    return 0 if ok else 1


def train(root: Path, steps: int = 20) -> int:
    """A few training steps of LeRobot's stock ACT policy on the export (CPU): LeRobot's
    own feature mapping, normalising processors, dataset with the policy's
    ``delta_timestamps`` and its loss; passes when every loss is finite and the last 5
    average below the first 5."""
    import torch
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.datasets.utils import dataset_to_policy_features
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    torch.manual_seed(0)
    meta = LeRobotDatasetMetadata("egospeedup/export", root=root)
    feats = dataset_to_policy_features(meta.features)
    outputs = {k: f for k, f in feats.items() if f.type is FeatureType.ACTION}
    inputs = {k: f for k, f in feats.items() if k not in outputs}
    cfg = ACTConfig(
        input_features=inputs, output_features=outputs, chunk_size=HORIZON,
        n_action_steps=HORIZON // 2, dim_model=64, dim_feedforward=128, n_heads=4,
        n_encoder_layers=1, n_decoder_layers=1, latent_dim=8, device="cpu",
    )  # fmt: skip
    policy = ACTPolicy(cfg)
    policy.train()
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ds = LeRobotDataset(
        "egospeedup/export",
        root=root,
        delta_timestamps={"action": [i / meta.fps for i in cfg.action_delta_indices]},
    )
    loader = torch.utils.data.DataLoader(ds, batch_size=16, shuffle=True, drop_last=True)
    opt = torch.optim.AdamW(policy.parameters(), lr=3e-4)
    losses = []
    it = iter(loader)
    for _ in range(steps):
        try:
            batch = next(it)
        except StopIteration:
            it = iter(loader)
            batch = next(it)
        loss, _ = policy.forward(pre(batch))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    ok = all(np.isfinite(losses)) and np.mean(losses[-5:]) < np.mean(losses[:5])
    print(
        f"{'ok  ' if ok else 'FAIL'} {steps} steps of LeRobot's ACT on "
        f"{', '.join(inputs)} -> action: loss {losses[0]:.3f} -> {losses[-1]:.3f}"
    )
    print("lerobot-check: " + ("passed" if ok else "FAILED"))
    return 0 if ok else 1


def main(argv: list[str]) -> int:
    if (
        len(argv) < 2
        or argv[0] not in ("expect", "load", "train")
        or (argv[0] == "load" and len(argv) != 3)
    ):
        print(__doc__, file=sys.stderr)
        return 2
    if argv[0] == "expect":
        expect(Path(argv[1]), Path(argv[2]), *argv[3:5])
        return 0
    if argv[0] == "train":
        return train(Path(argv[1]))
    return load(Path(argv[1]), Path(argv[2]))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
