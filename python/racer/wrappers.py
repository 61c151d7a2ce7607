"""Observation wrappers.

`SeedObservation` is the seed paper's observation (section 2): the 64 LiDAR readings first,
then the stereo pair, as one float32 vector of 64 + 2 × 120 × 160 = 38 464 values, which the
paper's encoder splits back into its LiDAR prefix and camera tail. Camera values stay 0-255
(the policy scales them); LiDAR stays in metres.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class SeedObservation(gym.ObservationWrapper):
    """One flat float32 vector: `LIDAR` first, then each camera (CHW, row-major) in the
    order of the observation space. Works on `racer/TimeTrial-v0` and friends and on
    `racer/DeepRacer-v0`; an env without LiDAR or cameras gives just the other part."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict):
            raise TypeError(f"SeedObservation needs a Dict observation space, not {type(space).__name__}")
        unknown = [k for k in space.spaces if k != "LIDAR" and "CAMERA" not in k]
        if unknown:
            raise ValueError(f"SeedObservation flattens LIDAR and camera sensors, not {', '.join(unknown)}")
        self.keys = (["LIDAR"] if "LIDAR" in space.spaces else []) + [k for k in space.spaces if "CAMERA" in k]
        lows = [np.broadcast_to(np.asarray(space[k].low, np.float32), space[k].shape).ravel() for k in self.keys]
        highs = [np.broadcast_to(np.asarray(space[k].high, np.float32), space[k].shape).ravel() for k in self.keys]
        self.sizes = [int(np.prod(space[k].shape)) for k in self.keys]
        self.observation_space = spaces.Box(np.concatenate(lows), np.concatenate(highs), dtype=np.float32)

    def observation(self, observation: dict) -> np.ndarray:
        return np.concatenate([np.asarray(observation[k], np.float32).ravel() for k in self.keys])
