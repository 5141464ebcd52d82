"""LeRobot's own ACT, trained on the tool's export and executed faster in the simulation.

Runs in the LeRobot side environment (``make lerobot-act`` builds it: ``.venv-lerobot``
with the ``lerobot`` package, and this project installed there without its requirements
beside MuJoCo and Ruckig, the versions of the project's own environment):

    python experiments/lerobot_act/act.py train DATASET OUT --seed S [--steps N]
    python experiments/lerobot_act/act.py eval TASK RUNS_DIR OUT [--trials N] [--workers W]
        [--tempo TEMPO.csv]

``train`` fits a stock ``lerobot.policies.act`` policy (its config, its normalising
processors, its loss; state-only: ``observation.state`` and
``observation.environment_state`` as ``export-lerobot --state/--env-state`` wrote them)
with the chunk of the tool's policies (16 actions, 8 executed per plan) and saves it
with ``save_pretrained`` beside the dataset statistics. ``eval`` evaluates
``RUNS_DIR/seed*`` closed-loop in the tool's simulation through
``egospeedup.execution.Executor``: ACT predicts its chunk (``predict_action_chunk``: its
VAE's latent at zero, deterministic), the executor executes it at 1x, 2x and the human's
phase tempo, one row each, paired trial for trial, with the arm's rated limits and every
trial's peak speeds, as ``egospeedup eval`` writes them.

ACT's own action queue and temporal ensembling are not used: the executor owns the
queue (executing ``round(8 / v)`` resampled entries per plan), and temporal ensembling
(averaging the chunks predicted at every step for the same future step) would need a
chunk per control period and a fixed mapping of steps to time, which a resampled
execution changes. ACT conditions on one observation (LeRobot's ACT takes
``n_obs_steps = 1``), so the rebuilt history is the recorded one.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HORIZON, PLAN = 16, 8
STATE = {"block": "joint_pos,gripper,tcp_pos", "rope": "joint_pos,gripper,tcp_pos"}
ENV = {
    "block": "block_poses,block_rel,tray_pos,tray_rel",
    "rope": "rope_keypoints,grasp_rel,far_rel,grasp_yaw",
}
# the budget: what two cores afford beside the paper's trainings (docs/lerobot.md)
STEPS, BATCH, LR = 4000, 64, 3e-4
MODEL = dict(
    dim_model=128, dim_feedforward=512, n_heads=4, n_encoder_layers=2, n_decoder_layers=1,
    n_vae_encoder_layers=2, latent_dim=16,
)  # fmt: skip


def _config(meta):
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.utils import dataset_to_policy_features
    from lerobot.policies.act.configuration_act import ACTConfig

    feats = dataset_to_policy_features(meta.features)
    outputs = {k: f for k, f in feats.items() if f.type is FeatureType.ACTION}
    inputs = {k: f for k, f in feats.items() if k not in outputs}
    return ACTConfig(
        input_features=inputs, output_features=outputs, chunk_size=HORIZON,
        n_action_steps=PLAN, device="cpu", **MODEL,
    )  # fmt: skip


def train(dataset: Path, out: Path, seed: int, steps: int) -> None:
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    torch.manual_seed(seed)
    torch.set_num_threads(1)
    meta = LeRobotDatasetMetadata("egospeedup/export", root=dataset)
    cfg = _config(meta)
    policy = ACTPolicy(cfg)
    policy.train()
    pre, _ = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    ds = LeRobotDataset(
        "egospeedup/export",
        root=dataset,
        delta_timestamps={"action": [i / meta.fps for i in cfg.action_delta_indices]},
    )
    gen = torch.Generator().manual_seed(seed)
    loader = torch.utils.data.DataLoader(
        ds, batch_size=BATCH, shuffle=True, drop_last=True, generator=gen
    )
    opt = torch.optim.AdamW(policy.parameters(), lr=LR, weight_decay=1e-4)
    log, it, t0 = [], iter(loader), time.perf_counter()
    for step in range(1, steps + 1):
        try:
            batch = next(it)
        except StopIteration:
            it = iter(loader)
            batch = next(it)
        loss, parts = policy.forward(pre(batch))
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 10.0)
        opt.step()
        if step % 100 == 0 or step == steps:
            log.append({"step": step, "loss": float(loss.detach()), **parts})
            print(f"act train: {step}/{steps} loss {float(loss.detach()):.4f}", flush=True)
    tmp = out.with_name(out.name + ".tmp")
    tmp.mkdir(parents=True, exist_ok=True)
    policy.save_pretrained(tmp)
    torch.save(meta.stats, tmp / "dataset_stats.pt")
    (tmp / "train_log.json").write_text(
        json.dumps(
            {
                "dataset": str(dataset),
                "seed": seed,
                "steps": steps,
                "batch": BATCH,
                "lr": LR,
                "model": MODEL,
                "chunk": HORIZON,
                "wall_s": round(time.perf_counter() - t0, 1),
                "log": log,
            },
            indent=1,
        )
    )
    tmp.rename(out)


@dataclass(frozen=True)
class ACTMember:
    """One trained ACT behind an Executor, made in an evaluation worker (picklable)."""

    run: str
    task: str
    tempo: object  # an ExecTempo or None

    def __call__(self, env):
        import torch
        from lerobot.policies.act.modeling_act import ACTPolicy
        from lerobot.policies.factory import make_pre_post_processors

        from egospeedup.eval.rollout import task_schema
        from egospeedup.execution import Executor, GripperDecoder
        from egospeedup.sim import constants as C

        torch.set_num_threads(1)
        policy = ACTPolicy.from_pretrained(self.run)
        policy.eval()
        stats = torch.load(Path(self.run) / "dataset_stats.pt", weights_only=False)
        pre, post = make_pre_post_processors(policy.config, dataset_stats=stats)
        state, envk = STATE[self.task].split(","), ENV[self.task].split(",")

        def flatten(obs):
            return np.concatenate(
                [np.asarray(obs[k], np.float32).reshape(-1) for k in state + envk]
            )

        ds = sum(int(np.asarray(env.observe()[k]).size) for k in state)

        @torch.no_grad()
        def chunk(history):
            o = torch.from_numpy(np.asarray(history[-1], np.float32))
            batch = pre({"observation.state": o[:ds], "observation.environment_state": o[ds:]})
            return post(policy.predict_action_chunk(batch))[0].numpy()

        return Executor(
            chunk,
            horizon=HORIZON,
            obs_steps=1,
            plan_steps=PLAN,
            tempo=self.tempo,
            schema=task_schema(env.task),
            object_key=env.task.motion_key(),
            gripper=GripperDecoder(index=C.GRIPPER_ACTION),
            flatten=flatten,
            ctrl_dt=env.ctrl_dt,
            action_dim=C.ACTION_DIM,
        )


def evaluate(task: str, runs: Path, out: Path, trials: int, workers: int, tempo: str) -> None:
    from egospeedup.eval.runner import EvalConfig, PolicyRow, evaluate_policies

    members = sorted(p for p in runs.iterdir() if p.name.startswith("seed") and p.is_dir())
    specs = ("1", "2", tempo)
    config = EvalConfig(task, trials=trials, workers=workers, exec_tempo=specs)
    rows = []
    for spec, et in zip(specs, config.executions):
        rows.append(
            PolicyRow(
                f"act {et.label()}" if spec != tempo else "act human tempo",
                tuple(ACTMember(str(m), task, et) for m in members),
                {
                    "runs": [
                        {"run_dir": str(m), **json.loads((m / "train_log.json").read_text())}
                        for m in members
                    ],
                    "execution": et.record(),
                    "policy": "lerobot ACT 0.4.4 (state only), egospeedup.execution.Executor",
                },
            )
        )
    for row in rows:
        for r in row.inputs["runs"]:
            r.pop("log", None)
    report = evaluate_policies(
        rows,
        config,
        out,
        progress=True,
        run_dirs={r.label: [str(m) for m in members] for r in rows},
    )
    print(report["table"])


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train")
    t.add_argument("dataset", type=Path)
    t.add_argument("out", type=Path)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--steps", type=int, default=STEPS)
    e = sub.add_parser("eval")
    e.add_argument("task")
    e.add_argument("runs", type=Path)
    e.add_argument("out", type=Path)
    e.add_argument("--trials", type=int, default=50)
    e.add_argument("--workers", type=int, default=2)
    e.add_argument("--tempo", required=True, help="the human's phase tempo table")
    a = ap.parse_args(argv)
    if a.cmd == "train":
        train(a.dataset, a.out, a.seed, a.steps)
    else:
        evaluate(a.task, a.runs, a.out, a.trials, a.workers, a.tempo)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
