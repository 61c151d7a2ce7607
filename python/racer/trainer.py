"""`racer.Trainer`: racer's own PPO (Rust, libtorch), one iteration at a time from Python.

The learner is the training wheel's (`pip install "racer-deepracer[train]"`); this class is
importable without it and says what to install when constructed."""

from __future__ import annotations

import json
import os
from typing import Any, Optional, Union

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

from racer._train import native
from racer.env import env_config

#: Experiment keys that describe a `racer train` run rather than the learner; a Trainer
#: accepts and ignores them, so an experiment TOML works unchanged.
_RUN_KEYS = {"name", "eval_interval", "eval_episodes", "checkpoint_interval", "final_checkpoint", "training_simtrace"}


class Trainer:
    """racer's PPO on N racer envs, driven by the caller.

    `config`: an experiment TOML path or dict with racer's experiment keys (`seed`,
    `num_envs`, `threads`, `device`, `iterations`, `race_type`, `[env]`, `[ppo]`, `[policy]`);
    keyword arguments override top-level keys. `train_iteration()` runs one rollout and
    update and returns its metrics; `save(dir)` / `restore(dir)` write and read racer's
    checkpoint format (what `racer eval` and `racer video` read).
    """

    def __init__(self, config: Union[None, str, os.PathLike, dict] = None, **overrides: Any):
        if isinstance(config, (str, os.PathLike)):
            path = os.fspath(config)
            with open(path, "rb") as f:
                table = tomllib.load(f)
            env_cfg = env_config(config=path)
        else:
            table = dict(config or {})
            env_cfg = env_config(config=table.get("env", {}), race_type=table.get("race_type"))
        table.update(overrides)
        if "init_from" in table:
            raise ValueError("init_from: a Trainer starts fresh; call restore(dir) to continue from a checkpoint")
        if "race_type" in overrides:
            env_cfg = env_config(config=table.get("env", {}), race_type=overrides["race_type"])
        spec = {k: v for k, v in table.items() if k not in _RUN_KEYS | {"race_type", "env"}}
        spec["env"] = env_cfg
        self._t = native().Trainer(json.dumps(spec))

    def train_iteration(self) -> dict:
        """One PPO iteration; its metrics (`rollout/ep_rew_mean`, `race/progress`,
        `train/approx_kl`, `time/fps`, ..., `iteration`, `global_step`)."""
        return self._t.train_iteration()

    def evaluate(self, episodes: int = 8, seed: Optional[int] = None, max_steps: Optional[int] = None) -> dict:
        """Deterministic episodes as `racer train`'s training-time evaluation runs them (one
        env per episode, env k starting at k/N of the lap on the first training track, seed
        `seed + 1_000_000`, at most 5 000 steps each); `seed` and `max_steps` override the
        protocol's. Returns `mean_return`, `completion_rate`, `progress`, ..."""
        return self._t.evaluate(episodes, seed, max_steps)

    def save(self, directory: Union[str, os.PathLike]) -> str:
        """Writes a checkpoint into `directory`; returns the checkpoint JSON's path."""
        return str(self._t.save(os.fspath(directory)))

    def restore(self, directory: Union[str, os.PathLike]) -> None:
        """Continues from the checkpoint `save` wrote (weights, Adam, RNG, counters)."""
        self._t.restore(os.fspath(directory))

    def set_hyperparameters(self, **ppo: Any) -> None:
        """Changes `[ppo]` values (`learning_rate`, `ent_coef`, `clip_range`, ...) from the next
        iteration on."""
        self._t.set_hyperparameters(json.dumps(ppo))

    @property
    def hyperparameters(self) -> dict:
        return json.loads(self._t.hyperparameters_json())

    @property
    def iteration(self) -> int:
        return self._t.iteration

    @property
    def global_step(self) -> int:
        return self._t.global_step
