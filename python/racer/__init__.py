"""racer: a fast, deterministic AWS DeepRacer simulator for Python.

    import gymnasium as gym
    import racer  # registers racer/TimeTrial-v0, racer/ObjectAvoidance-v0, racer/HeadToBot-v0

    env = gym.make("racer/TimeTrial-v0", track="reInvent2019_wide")
    envs = racer.VectorEnv(8, track="reInvent2019_wide", sensor=["LIDAR"])

Reward functions are the AWS ones: `def reward_function(params): ... return float(reward)`,
passed as `reward_function=` or named in a config (`reward_function = "my_reward.py"`).
"""

import gymnasium as gym

from racer import _racer
from racer._racer import Policy
from racer.env import RACE_TYPES, RacerEnv, RacerVectorEnv, env_config, render_frame
from racer.trainer import Trainer

VectorEnv = RacerVectorEnv

__all__ = [
    "Policy",
    "RACE_TYPES",
    "RacerEnv",
    "RacerVectorEnv",
    "Trainer",
    "VectorEnv",
    "env_config",
    "make",
    "make_vec",
    "render_frame",
    "track_names",
]

_IDS = {
    "racer/TimeTrial-v0": "time_trial",
    "racer/ObjectAvoidance-v0": "object_avoidance",
    "racer/HeadToBot-v0": "head_to_bot",
}


def track_names() -> list:
    """Every built-in track name (the three project tracks, then all simapp tracks)."""
    return _racer.track_names()


def make(race_type: str = "time_trial", **kwargs) -> RacerEnv:
    """One env: `race_type` is time_trial, object_avoidance or head_to_bot (or a registered
    id such as "racer/HeadToBot-v0"); other arguments as `RacerEnv`."""
    return RacerEnv(race_type=_IDS.get(race_type, race_type), **kwargs)


def make_vec(num_envs: int = 8, race_type: str = "time_trial", **kwargs) -> RacerVectorEnv:
    """N envs stepped in Rust; arguments as `RacerVectorEnv`."""
    return RacerVectorEnv(num_envs, race_type=_IDS.get(race_type, race_type), **kwargs)


for _id, _race in _IDS.items():
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point="racer.env:RacerEnv",
            vector_entry_point="racer.env:RacerVectorEnv",
            kwargs={"race_type": _race},
        )
