"""gymnasium environments over racer's Rust simulator.

`RacerEnv` is one car (`gymnasium.Env`); `RacerVectorEnv` is N cars stepped together in
Rust on all cores (`gymnasium.vector.VectorEnv`, same-step autoreset). Both take the same
configuration: a built-in track name, a racer TOML file or dict (the `[env]` keys of an
experiment, or a simulator TOML), a race type and keyword overrides of any `[env]` key.
"""

from __future__ import annotations

import json
import os
from typing import Any, Callable, Optional, Union

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from racer import _racer

ConfigLike = Union[None, str, os.PathLike, dict]

#: Obstacle and bot counts and the reward of each DeepRacer race type (as racer's
#: `race_type` key: time trial 0/0, object avoidance 6 boxes, head-to-bot 3 bots), read from
#: the simulator, which names them once.
RACE_TYPES: dict = dict(json.loads(_racer.race_types_json()))

RewardLike = Union[None, str, os.PathLike, Callable[[dict], float]]


def _reward_argument(reward_function: RewardLike, cfg: dict) -> Optional[Callable[[dict], float]]:
    """The `reward_function=` argument of an env: a callable is returned for the simulator to
    call; a name or a path is the `[env]` key's own form (a built-in reward such as
    `"time_trial"`, or a `.py` file, relative to the working directory) and goes into `cfg`;
    anything else is refused now, not at the first step."""
    if reward_function is None or callable(reward_function):
        return reward_function
    if isinstance(reward_function, (str, os.PathLike)):
        value = os.fspath(reward_function)
        if value.endswith(".py"):
            if not os.path.isfile(value):
                raise FileNotFoundError(f"reward_function {value!r}: no such file")
            value = os.path.abspath(value)
        cfg["reward_function"] = value
        return None
    raise TypeError(
        "reward_function must be a callable reward_function(params) -> float, a built-in reward "
        f"name or a path to a .py file, not {type(reward_function).__name__}"
    )


def env_config(
    track: Optional[str] = None,
    config: ConfigLike = None,
    race_type: Optional[str] = None,
    **overrides: Any,
) -> dict:
    """The full environment config (every `[env]` key) these arguments describe.

    `config`: a path to a TOML file (an experiment, whose `[env]` table and `race_type` are
    used, or a simulator TOML) or a dict of `[env]` keys. Then `race_type`, `track`
    (`world_name`) and `overrides` are applied, in that order. A relative `reward_function`
    file in a TOML is resolved against the TOML's folder.
    """
    cfg = json.loads(_racer.default_config_json())
    user: dict = {}
    if isinstance(config, (str, os.PathLike)):
        path = os.fspath(config)
        with open(path, "rb") as f:
            table = tomllib.load(f)
        user = dict(table.get("env", table)) if isinstance(table.get("env", None), dict) else dict(table)
        race_type = race_type or table.get("race_type")
        rf = user.get("reward_function")
        if isinstance(rf, str) and rf.endswith(".py") and not os.path.isabs(rf):
            user["reward_function"] = os.path.join(os.path.dirname(os.path.abspath(path)), rf)
    elif isinstance(config, dict):
        user = dict(config)
    elif config is not None:
        raise TypeError(f"config must be a TOML path or a dict of [env] keys, not {type(config).__name__}")
    if race_type is not None:
        if race_type not in RACE_TYPES:
            raise ValueError(f"race_type {race_type!r}: expected one of {', '.join(RACE_TYPES)}")
        cfg.update(RACE_TYPES[race_type])
    cfg.update(user)
    if track is not None:
        cfg["world_name"] = track
    cfg.update(overrides)
    return cfg


def _spaces(sim) -> tuple[spaces.Dict, spaces.Space]:
    parts = {}
    for name, dtype, shape, low, high in sim.observation_parts():
        if dtype == "u8":
            parts[name] = spaces.Box(0, 255, tuple(shape), np.uint8)
        else:
            parts[name] = spaces.Box(np.float32(low), np.float32(high), tuple(shape), np.float32)
    kind, n, low, high = sim.action_spec()
    if kind == "discrete":
        action = spaces.Discrete(n)
    else:
        action = spaces.Box(np.array(low, np.float32), np.array(high, np.float32), (n,), np.float32)
    return spaces.Dict(parts), action


class _Buffers:
    """Read-only numpy views of the simulator's step buffers (no copy; every step and reset
    overwrites them)."""

    def __init__(self, obs_space: spaces.Dict, sim):
        self.names = list(obs_space.spaces)
        self.obs, self.final_obs, self.rewards, self.terminated, self.truncated = sim.views()

    def obs_dict(self, i: Optional[int] = None, final: bool = False, copy: bool = True) -> dict:
        src = self.final_obs if final else self.obs
        if i is None:
            return {k: (a.copy() if copy else a) for k, a in zip(self.names, src)}
        return {k: a[i].copy() for k, a in zip(self.names, src)}


def _actions(space: spaces.Space, action, n: int) -> np.ndarray:
    if isinstance(space, spaces.Discrete):
        return np.ascontiguousarray(np.asarray(action, dtype=np.int64).reshape(n))
    return np.ascontiguousarray(np.asarray(action, dtype=np.float32).reshape(n * space.shape[0]))


def _seed_from(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**63 - 1))


class RacerEnv(gym.Env):
    """One DeepRacer car as a `gymnasium.Env`.

    Observations: a `Dict` keyed by the DeepRacer sensor names (`STEREO_CAMERAS`: uint8
    `(2, 120, 160)`; `LIDAR`: float32 `(64,)` in metres, 0.15 to 1.0; ...). Actions:
    `Discrete(n)` over the `model_metadata.json` action space, or a `Box` for a continuous
    one. `info` holds `reward_params` (the AWS params dict) and `episode_status`.

    `reward_function`: a Python callable `reward_function(params) -> float` (the AWS
    signature), used instead of the config's reward; or the `[env]` key's own form, a
    built-in reward name or a path to a `.py` file defining `reward_function`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}

    def __init__(
        self,
        track: Optional[str] = None,
        config: ConfigLike = None,
        race_type: Optional[str] = None,
        reward_function: RewardLike = None,
        render_mode: Optional[str] = None,
        **overrides: Any,
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        self.config = env_config(track, config, race_type, **overrides)
        reward = _reward_argument(reward_function, self.config)
        self._sim = _racer.Sim(json.dumps(self.config), 1, 0, 1, reward, False)
        self.observation_space, self.action_space = _spaces(self._sim)
        self.render_mode = render_mode
        self._buf = _Buffers(self.observation_space, self._sim)
        self._needs_reset = True

    def _info(self) -> dict:
        return {"reward_params": self._sim.params(0), "episode_status": self._sim.episode_status(0)}

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        s = _seed_from(self.np_random)
        if seed is not None:
            self._sim.reset(s)  # rewound: the same seed, the same episode
        else:
            self._sim.reset_env(0)  # the next start of the round robin
        self._needs_reset = False
        return self._buf.obs_dict(0), self._info()

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (and after an episode ends)")
        b = self._buf
        done = self._sim.step(_actions(self.action_space, action, 1))
        info = self._info()
        if done:
            self._needs_reset = True
            (_, ret, length, metrics), = self._sim.finished()
            info["episode"] = {"r": ret, "l": length, **metrics}
        return b.obs_dict(0), float(b.rewards[0]), bool(b.terminated[0]), bool(b.truncated[0]), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return render_frame(self._sim, 0, self._buf.obs_dict(0))

    def probe(self, x: float, y: float, heading: float) -> dict:
        """The reward params of a car at base_link `(x, y)` with `heading` degrees, on the
        first step of an episode started at waypoint 0 (`racer probe`). Call `reset()` after."""
        self._needs_reset = True
        return self._sim.probe(x, y, heading)


class RacerVectorEnv(VectorEnv):
    """N DeepRacer cars stepped together in Rust (all cores; the GIL is released while the
    physics and cameras run), as a `gymnasium.vector.VectorEnv` with same-step autoreset:
    an episode that ends is reset in that step, its last observation in
    `info["final_obs"]` and its summary in `info["final_info"]` (masks `_final_obs`,
    `_final_info`), as gymnasium 1.x specifies.

    `copy=False` returns the step's observation arrays themselves (overwritten by the next
    step) instead of copies.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 8,
        track: Optional[str] = None,
        config: ConfigLike = None,
        race_type: Optional[str] = None,
        reward_function: RewardLike = None,
        threads: Optional[int] = None,
        copy: bool = True,
        render_mode: Optional[str] = None,
        **overrides: Any,
    ):
        if num_envs < 1:
            raise ValueError(f"num_envs = {num_envs}: expected at least 1")
        self.config = env_config(track, config, race_type, **overrides)
        reward = _reward_argument(reward_function, self.config)
        self._sim = _racer.Sim(json.dumps(self.config), num_envs, 0, threads, reward, True)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self._sim)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = render_mode
        self.copy = copy
        self._buf = _Buffers(self.single_observation_space, self._sim)

    def reset(self, *, seed: Optional[Union[int, list]] = None, options: Optional[dict] = None):
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        super().reset(seed=seed)
        self._sim.reset(_seed_from(self.np_random))
        return self._buf.obs_dict(copy=self.copy), {}

    def step(self, actions):
        b = self._buf
        done = self._sim.step(_actions(self.single_action_space, actions, self.num_envs))
        infos: dict = {}
        if done:
            for i, ret, length, metrics in self._sim.finished():
                final_info = {"episode": {"r": ret, "l": length}, **metrics}
                infos = self._add_info(infos, {"final_obs": b.obs_dict(i, final=True), "final_info": final_info}, i)
        return (
            b.obs_dict(copy=self.copy),
            b.rewards.astype(np.float64) if self.copy else b.rewards,
            b.terminated.copy() if self.copy else b.terminated,
            b.truncated.copy() if self.copy else b.truncated,
            infos,
        )

    def params(self, i: int) -> dict:
        """Env `i`'s AWS reward params of the last step."""
        return self._sim.params(i)

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return render_frame(self._sim, 0, self._buf.obs_dict(0))


def render_frame(sim, i: int, obs: dict, size: int = 360) -> np.ndarray:
    """An RGB picture of env `i`: the track from above with the car, and beside it the
    camera images when the car has cameras (greyscale, as the car sees them)."""
    centre, inner, outer = sim.track_lines(i)
    pts = np.array(inner + outer + centre)
    lo, hi = pts.min(axis=0) - 0.3, pts.max(axis=0) + 0.3
    scale = (size - 1) / float((hi - lo).max())
    img = np.full((size, size, 3), (30, 110, 40), np.uint8)

    margin = (size - 1 - (hi - lo) * scale) / 2.0  # centre the track in the square

    def to_px(p):
        p = (np.asarray(p) - lo) * scale + margin
        return np.clip(p[:, 0], 0, size - 1).astype(int), np.clip(size - 1 - p[:, 1], 0, size - 1).astype(int)

    def poly(line, colour):
        line = np.asarray(line)
        a, z = line[:-1], line[1:]
        seg = np.linspace(0, 1, 40)[None, :, None]
        dense = (a[:, None, :] * (1 - seg) + z[:, None, :] * seg).reshape(-1, 2)
        x, y = to_px(dense)
        img[y, x] = colour

    poly(inner, (240, 240, 240))
    poly(outer, (240, 240, 240))
    poly(centre, (240, 200, 0))
    cx, cy, yaw = sim.car_pose(i)
    car = np.array([[cx + dx * np.cos(yaw) - dy * np.sin(yaw), cy + dx * np.sin(yaw) + dy * np.cos(yaw)]
                    for dx in np.linspace(-0.12, 0.25, 12) for dy in np.linspace(-0.08, 0.08, 6)])
    x, y = to_px(car)
    img[y, x] = (220, 30, 30)
    frames = [v for k, v in obs.items() if v.dtype == np.uint8 and v.ndim == 3]
    if not frames:
        return img
    cams = np.concatenate([np.concatenate(list(f), axis=1) if f.shape[0] <= 2 else f.transpose(1, 2, 0) for f in frames], axis=0)
    if cams.ndim == 2:
        cams = np.repeat(cams[:, :, None], 3, axis=2)
    h = size
    w = int(round(cams.shape[1] * h / cams.shape[0]))
    ys = (np.arange(h) * cams.shape[0] / h).astype(int)
    xs = (np.arange(w) * cams.shape[1] / w).astype(int)
    return np.concatenate([img, cams[ys][:, xs]], axis=1)
