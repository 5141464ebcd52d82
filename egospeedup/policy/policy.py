"""A trained policy: load a run directory, predict action chunks in original units."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from egospeedup.errors import InputError
from egospeedup.policy.config import TrainConfig
from egospeedup.policy.flow import sample
from egospeedup.policy.normalizer import MinMax
from egospeedup.policy.train import CHECKPOINT, build_model, chunk_base


class Policy:
    """The EMA network of a run with its normalisers.

    ``predict(obs_history)`` takes the last S observation steps, each a dict of the run's
    ``obs_keys`` (or an (S, D) array of them concatenated), and returns an (H, A) chunk.
    """

    def __init__(
        self, run_dir: str | Path, device: str = "cpu", flow_steps: int | None = None, seed: int = 0
    ) -> None:
        run_dir = Path(run_dir)
        path = run_dir / CHECKPOINT
        if not path.is_file():
            raise InputError(
                run_dir,
                "",
                f"has no {CHECKPOINT}; expected a run directory from `egospeedup train`",
            )
        try:
            ck = torch.load(path, map_location=device, weights_only=True)
        except Exception as exc:  # a corrupt or foreign file
            raise InputError(
                path, "", f"cannot be loaded as an egospeedup checkpoint ({type(exc).__name__})"
            ) from None
        self.cfg = TrainConfig.from_dict(json.loads(ck["config"]))
        self.meta = json.loads(ck["meta"])
        self.device = torch.device(device)
        self.model = build_model(self.meta, self.cfg).to(self.device)
        self.model.load_state_dict(ck["ema"])
        self.model.eval()
        self.obs_norm = MinMax.from_state(ck["obs_norm"]).to(self.device)
        self.act_norm = MinMax.from_state(ck["act_norm"]).to(self.device)
        self.flow_steps = flow_steps or self.cfg.flow_steps
        self.step = int(ck["step"])
        self.generator = torch.Generator(device=self.device).manual_seed(seed)

    @property
    def obs_keys(self) -> list[str]:
        return list(self.meta["obs_keys"])

    @property
    def horizon(self) -> int:
        return int(self.meta["horizon"])

    @property
    def action_dim(self) -> int:
        return int(self.meta["action_dim"])

    @property
    def obs_steps(self) -> int:
        return int(self.cfg.obs_steps)

    def flatten(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One observation dict -> the (D,) vector the network was trained on."""
        return np.concatenate(
            [np.asarray(obs[k], dtype=np.float32).reshape(-1) for k in self.obs_keys]
        )

    @torch.inference_mode()
    def predict(self, obs_history, flow_steps: int | None = None) -> np.ndarray:
        """(S, D) array or list of S obs dicts -> (H, A) action chunk in original units."""
        if (
            isinstance(obs_history, (list, tuple))
            and obs_history
            and isinstance(obs_history[0], dict)
        ):
            arr = np.stack([self.flatten(o) for o in obs_history])
        else:
            arr = np.asarray(obs_history, dtype=np.float32)
        if arr.shape != (self.obs_steps, self.meta["obs_dim"]):
            raise ValueError(
                f"obs_history has shape {arr.shape}; expected ({self.obs_steps}, {self.meta['obs_dim']})"
            )
        obs = self.obs_norm.encode(torch.from_numpy(arr).to(self.device))[None]
        x = sample(
            self.model,
            obs,
            self.horizon,
            self.action_dim,
            flow_steps or self.flow_steps,
            self.generator,
        )
        chunk = self.act_norm.decode(x[0]).cpu().numpy()
        return chunk + chunk_base(arr[-1:], self.meta.get("relative"), self.action_dim)
