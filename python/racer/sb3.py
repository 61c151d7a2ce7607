"""Stable-Baselines3 adapter: racer's Rust-stepped vector env as an SB3 `VecEnv`.

    from stable_baselines3 import PPO
    from racer.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(8, track="reInvent2019_wide")
    PPO("MultiInputPolicy", venv).learn(100_000)

SB3 cannot take a `gymnasium.vector.VectorEnv`; without this it would step N Python envs
one after the other (`DummyVecEnv`). This keeps the stepping in Rust on all cores and gives
SB3 what its own `VecEnv`s give: auto-reset, `infos[i]["terminal_observation"]`,
`infos[i]["TimeLimit.truncated"]` and `infos[i]["episode"]` (as `Monitor` writes it).
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from racer.env import RacerVectorEnv


class RacerSB3VecEnv(VecEnv):
    """An SB3 `VecEnv` over a `RacerVectorEnv` (same-step autoreset)."""

    def __init__(self, env: RacerVectorEnv):
        self.env = env
        self._actions = None
        self._seed: Optional[int] = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    def reset(self):
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, term, trunc, info = self.env.step(self._actions)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if "_final_obs" in info:
            for i in np.flatnonzero(info["_final_obs"]):
                fi = info["final_info"]
                infos[i] = {
                    "terminal_observation": info["final_obs"][i],
                    "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                    "episode": {"r": float(fi["episode"]["r"][i]), "l": int(fi["episode"]["l"][i]), "t": 0.0},
                    "progress": float(fi["progress"][i]),
                    "completed": float(fi["completed"][i]),
                }
        return obs, rewards.astype(np.float32), term | trunc, infos

    def seed(self, seed: Optional[int] = None):
        self._seed = seed
        return [seed] * self.num_envs

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
        return [getattr(self.env, method_name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list:
        return [False] * len(self._indices(indices))

    def _indices(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices


def make_sb3_vec_env(num_envs: int = 8, **kwargs) -> RacerSB3VecEnv:
    """`RacerVectorEnv(num_envs, **kwargs)` as an SB3 `VecEnv`."""
    return RacerSB3VecEnv(RacerVectorEnv(num_envs, **kwargs))
