"""`racer/DeepRacer-v0`: the API of the `deepracer` gym package (PyPI 0.1.4) on racer's simulator.

A script written for `deepracer` runs with two lines changed: `import deepracer` becomes
`import racer`, and the id `"deepracer-v0"` becomes `"racer/DeepRacer-v0"`. What stays the
same (read from deepracer 0.1.4's source):

- the keyword arguments `agent_config` (model_metadata.json form, shallow-merged over the
  package's default: the paper's five actions, stereo cameras + LiDAR, discrete),
  `track_config` (`environment_params.yaml` keys with string values, shallow-merged over its
  defaults), `reward_function(params)`, `world_name` and `evaluation`; `render_mode`,
  `image`, `cpus`, `memory`, `cache`, `manage_container`, `host` and `port` are accepted and
  have nothing to do here (there is no container);
- the observation `Dict` of exactly the configured sensors: `STEREO_CAMERAS` uint8
  `(2, 120, 160)`, `FRONT_FACING_CAMERA` uint8 `(1, 120, 160)` (one grey channel: what the
  simapp's network and the car see, docs/interop.md), `LIDAR` float32 `(64,)` with the
  space's `low=0.15, high=inf` and readings up to 2 m, as the package's patched simulator;
- `Discrete(n)` over the action list, or `Box(-1, 1, (2,), float64)` as
  `[steering, speed]` scaled onto the continuous action space's bounds;
- the reward is `reward_function(info["reward_params"])`, the package's centre-line function
  when none is given; `info` holds `reward_params`, `episode_status` (a dict of the six
  booleans `lap_complete`, `crashed`, `reversed`, `off_track`, `immobilized`, `time_up`) and
  `goal` (None); `terminated` is a lap, crash, reversal or going off track, `truncated` the
  rest;
- stepping a finished episode returns its last step again; `render()` returns the camera
  image (stereo side by side, greyscale as RGB) whatever the render mode; `close(cache=...)`.

What differs: `reset()` returns the new episode's first observation (the package drives one
dummy step first and returns what follows it); `reset(seed=...)` seeds the simulator, so
episodes repeat (the package's simulator cannot be seeded). Keys racer cannot honour
(`IS_OBSTACLE_BOT_CAR = "true"`, `ENABLE_DOMAIN_RANDOMIZATION = "true"`, `RACE_TYPE =
"HEAD_TO_MODEL"`, a sensor the package does not know, ...) are refused with an error that
names the key. Any racer `[env]` key can be set on top with `config={...}` (for example
`{"lidar": {"max_range": 1.0}}`).
"""

from __future__ import annotations

import copy
import json
from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from racer import _racer
from racer.env import RacerEnv

#: deepracer 0.1.4's `defaults/agent_params.json`.
DEFAULT_AGENT_CONFIG: dict = {
    "action_space": [
        {"steering_angle": 30, "speed": 0.6},
        {"steering_angle": 15, "speed": 0.6},
        {"steering_angle": 0, "speed": 0.6},
        {"steering_angle": -15, "speed": 0.6},
        {"steering_angle": -30, "speed": 0.6},
    ],
    "sensor": ["STEREO_CAMERAS", "LIDAR"],
    "neural_network": "DEEP_CONVOLUTIONAL_NETWORK_SHALLOW",
    "action_space_type": "discrete",
    "version": "6",
}

#: deepracer 0.1.4's `defaults/environment_params.yaml`.
DEFAULT_TRACK_CONFIG: dict = {
    "WORLD_NAME": "reInvent2019_wide",
    "CHANGE_START_POSITION": "true",
    "ALTERNATE_DRIVING_DIRECTION": "true",
    "NUMBER_OF_OBSTACLES": "0",
    "IS_OBSTACLE_BOT_CAR": "false",
    "RANDOMIZE_OBSTACLE_LOCATIONS": "true",
    "IS_LANE_CHANGE": "false",
    "LOWER_LANE_CHANGE_TIME": "3.0",
    "UPPER_LANE_CHANGE_TIME": "5.0",
    "LANE_CHANGE_DISTANCE": "1.0",
    "NUMBER_OF_BOT_CARS": "0",
    "MIN_DISTANCE_BETWEEN_BOT_CARS": "2.0",
    "RANDOMIZE_BOT_CAR_LOCATIONS": "true",
    "BOT_CAR_SPEED": "0.2",
    "ENABLE_DOMAIN_RANDOMIZATION": "false",
    "MIN_DISTANCE_BETWEEN_OBSTACLES": "16.0",
    "RESET_BEHIND_DIST": "1.5",
    "RESET_AHEAD_DIST": "1.0",
    "ENABLE_MERCY_RESET": "true",
    "MAX_RESETS_AFTER_CRASH": "3",
}

#: track_config keys that are racer `[env]` keys (racer's names are these, lower-cased).
_MAPPED = {
    "WORLD_NAME", "REVERSE_DIR", "CHANGE_START_POSITION", "ALTERNATE_DRIVING_DIRECTION", "START_POSITION",
    "ROUND_ROBIN_ADVANCE_DIST", "NUMBER_OF_OBSTACLES", "RANDOMIZE_OBSTACLE_LOCATIONS", "OBJECT_POSITIONS",
    "MIN_DISTANCE_BETWEEN_OBSTACLES", "NUMBER_OF_BOT_CARS", "BOT_CAR_SPEED", "RANDOMIZE_BOT_CAR_LOCATIONS",
    "MIN_DISTANCE_BETWEEN_BOT_CARS", "IS_LANE_CHANGE", "LOWER_LANE_CHANGE_TIME", "UPPER_LANE_CHANGE_TIME",
    "LANE_CHANGE_DISTANCE", "PENALTY_SECONDS", "NUMBER_OF_REVERSE_COUNTS",
}

#: Keys with nothing to simulate here (cosmetics, the simapp's worker and video settings),
#: accepted with any value.
_COSMETIC = {"CAR_COLOR", "BODY_SHELL_TYPE", "CAMERA_MAIN_ENABLE", "CAMERA_SUB_ENABLE", "NUM_WORKERS", "IS_CONTINUOUS", "NUMBER_OF_RESETS"}

#: Keys racer can honour only at the package's default value, and why.
_ONLY_DEFAULT = {
    "IS_OBSTACLE_BOT_CAR": ("false", "racer's obstacles are boxes; use NUMBER_OF_BOT_CARS for bot cars"),
    "ENABLE_DOMAIN_RANDOMIZATION": ("false", "racer randomises through its own [randomization] table (config={'randomization': {...}})"),
    "RESET_BEHIND_DIST": ("1.5", "a training episode ends at a crash here, as in the simapp's training; the resets after a crash are `racer race`'s"),
    "RESET_AHEAD_DIST": ("1.0", "a training episode ends at a crash here, as in the simapp's training; the resets after a crash are `racer race`'s"),
    "ENABLE_MERCY_RESET": ("true", "a training episode ends at a crash here, as in the simapp's training; the resets after a crash are `racer race`'s"),
    "MAX_RESETS_AFTER_CRASH": ("3", "a training episode ends at a crash here, as in the simapp's training; the resets after a crash are `racer race`'s"),
}

_RACE_TYPES = {"TIME_TRIAL", "OBJECT_AVOIDANCE", "HEAD_TO_BOT"}

_SENSORS = {"STEREO_CAMERAS", "FRONT_FACING_CAMERA", "LIDAR"}

_STATUS = ("lap_complete", "crashed", "reversed", "off_track", "immobilized", "time_up")

#: The container's inert keyword arguments.
_CONTAINER_KWARGS = {"image", "cpus", "memory", "cache", "manage_container", "host", "port"}


def default_reward_function(params: dict) -> float:
    """deepracer's default reward (the AWS centre-line example)."""
    track_width = params["track_width"]
    distance_from_center = params["distance_from_center"]
    if distance_from_center <= 0.1 * track_width:
        return 1.0
    if distance_from_center <= 0.25 * track_width:
        return 0.5
    if distance_from_center <= 0.5 * track_width:
        return 0.1
    return 1e-3


def _truthy(key: str, value: Any) -> bool:
    text = str(value).strip().lower()
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise ValueError(f'track_config {key} = {value!r}: expected "true" or "false"')


def _number(key: str, value: Any, kind: type) -> Any:
    try:
        number = float(str(value))
        if kind is int:
            if number != int(number) or number < 0:
                raise ValueError
            return int(number)
        return number
    except ValueError:
        expected = "a whole number >= 0" if kind is int else "a number"
        raise ValueError(f"track_config {key} = {value!r}: expected {expected} (as a string, e.g. \"2\")") from None


def _agent_config(agent_config: Optional[dict]) -> dict:
    if agent_config is not None and not isinstance(agent_config, dict):
        raise TypeError(f"agent_config must be a dict in model_metadata.json form, not {type(agent_config).__name__}")
    cfg = {**copy.deepcopy(DEFAULT_AGENT_CONFIG), **copy.deepcopy(agent_config or {})}
    kind = cfg.get("action_space_type", "discrete" if isinstance(cfg["action_space"], list) else "continuous")
    if kind == "discrete" and not isinstance(cfg["action_space"], list):
        raise ValueError("agent_config action_space_type is discrete but action_space is not a list of {steering_angle, speed}")
    if kind == "continuous" and not isinstance(cfg["action_space"], dict):
        raise ValueError("agent_config action_space_type is continuous but action_space is not {steering_angle: {low, high}, speed: {low, high}}")
    if kind not in ("discrete", "continuous"):
        raise ValueError(f"agent_config action_space_type {kind!r}: expected 'discrete' or 'continuous'")
    if cfg.get("training_algorithm", "clipped_ppo") != "clipped_ppo":
        raise ValueError(f"agent_config training_algorithm {cfg['training_algorithm']!r}: racer/DeepRacer-v0 has clipped_ppo's action scaling only")
    sensors = cfg.get("sensor")
    if not isinstance(sensors, list) or not sensors:
        raise ValueError("agent_config sensor: expected a non-empty list such as ['STEREO_CAMERAS', 'LIDAR']")
    for s in sensors:
        if s not in _SENSORS:
            raise ValueError(f"agent_config sensor {s!r}: expected one of {', '.join(sorted(_SENSORS))}")
    if sum(s != "LIDAR" for s in sensors) > 1:
        raise ValueError("agent_config sensor: at most one camera sensor is allowed")
    if sensors == ["LIDAR"]:
        raise ValueError("agent_config sensor: LIDAR cannot be the only sensor; pair it with a camera")
    cfg["action_space_type"] = kind
    return cfg


def _env_keys(track_config: Optional[dict], world_name: Optional[str], evaluation: bool) -> dict:
    """racer `[env]` keys for a deepracer track_config (and world_name / evaluation)."""
    if track_config is not None and not isinstance(track_config, dict):
        raise TypeError(f"track_config must be a dict of environment_params.yaml keys, not {type(track_config).__name__}")
    merged = {**DEFAULT_TRACK_CONFIG, **(track_config or {})}
    if evaluation and world_name is not None:
        # The package's evaluation mode: the evaluation track, and of the track_config only
        # the obstacle and bot counts (its entrypoint skips the rest of the merge).
        kept = {k: merged[k] for k in ("NUMBER_OF_OBSTACLES", "NUMBER_OF_BOT_CARS")}
        merged = {**DEFAULT_TRACK_CONFIG, **kept, "WORLD_NAME": world_name}
    elif world_name is not None:
        merged["WORLD_NAME"] = world_name
    defaults = json.loads(_racer.default_config_json())
    env: dict = {}
    for key, value in merged.items():
        if key in _COSMETIC:
            continue
        if key == "RACE_TYPE":
            if str(value) not in _RACE_TYPES:
                raise ValueError(f"track_config RACE_TYPE = {value!r}: racer races {', '.join(sorted(_RACE_TYPES))} (not HEAD_TO_MODEL)")
            continue  # the obstacle and bot counts make the race type, as in the simapp
        if key in _ONLY_DEFAULT:
            default, why = _ONLY_DEFAULT[key]
            if str(value).strip().lower() != default:
                raise ValueError(f"track_config {key} = {value!r}: racer/DeepRacer-v0 supports only {default!r} ({why})")
            continue
        if key not in _MAPPED:
            raise ValueError(
                f"track_config key {key!r} is not one racer/DeepRacer-v0 knows; it takes the keys of deepracer's "
                f"environment_params.yaml ({', '.join(sorted(_MAPPED | set(_ONLY_DEFAULT) | _COSMETIC | {'RACE_TYPE'}))})"
            )
        name = key.lower()
        default = defaults[name]
        if name == "world_name":
            if str(value) not in _racer.track_names():
                raise ValueError(f"track_config WORLD_NAME = {value!r}: not a DeepRacer track (racer.track_names() lists them)")
            env[name] = str(value)
        elif name == "object_positions":
            if not isinstance(value, (list, tuple)):
                raise ValueError(f'track_config OBJECT_POSITIONS = {value!r}: expected a list of "progress, lane" strings')
            env[name] = [str(v) for v in value]
        elif isinstance(default, bool):
            env[name] = _truthy(key, value)
        elif isinstance(default, int):
            env[name] = _number(key, value, int)
        else:
            env[name] = _number(key, value, float)
    return env


class DeepRacerEnv(gym.Env):
    """The `deepracer` package's `DeepracerGymEnv` on racer's simulator (see the module doc)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 30}

    def __init__(
        self,
        agent_config: Optional[dict] = None,
        track_config: Optional[dict] = None,
        reward_function: Optional[Callable[[dict], float]] = None,
        world_name: Optional[str] = None,
        evaluation: bool = False,
        render_mode: str = "rgb_array",
        config: Optional[dict] = None,
        **kwargs: Any,
    ):
        unknown = set(kwargs) - _CONTAINER_KWARGS
        if unknown:
            raise TypeError(f"racer/DeepRacer-v0 got unexpected keyword argument(s) {', '.join(sorted(unknown))}")
        if render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: expected 'rgb_array' or 'human'")
        if reward_function is not None and not callable(reward_function):
            raise TypeError("reward_function must be a callable reward_function(params) -> float")
        self.agent_config = _agent_config(agent_config)
        env = _env_keys(track_config, world_name, evaluation)
        env["sensor"] = list(self.agent_config["sensor"])
        env["action_space"] = self.agent_config["action_space"]
        # The package's simulator is patched to a 2 m LiDAR.
        env["lidar"] = {"max_range": 2.0}
        for key, value in (config or {}).items():
            if isinstance(value, dict) and isinstance(env.get(key), dict):
                env[key] = {**env[key], **value}
            else:
                env[key] = value
        self.reward_function = reward_function or default_reward_function
        self.render_mode = render_mode
        self._env = RacerEnv(config=env, reward_function=self.reward_function)
        self._continuous = self.agent_config["action_space_type"] == "continuous"
        if self._continuous:
            self.action_space = spaces.Box(low=-1, high=1, shape=(2,), dtype=np.float64)
        else:
            self.action_space = spaces.Discrete(len(self.agent_config["action_space"]))
        parts = {}
        for s in self.agent_config["sensor"]:
            if s == "LIDAR":
                parts[s] = spaces.Box(low=0.15, high=float("inf"), shape=(64,), dtype=np.float32)
            else:
                parts[s] = spaces.Box(low=0, high=255, shape=self._env.observation_space[s].shape, dtype=np.uint8)
        self.observation_space = spaces.Dict(parts)
        self._last: Optional[tuple] = None

    def _observation(self, obs: dict) -> dict:
        out = {k: obs[k] for k in self.observation_space.spaces}
        if "LIDAR" in out:
            out["LIDAR"] = np.maximum(out["LIDAR"], np.float32(0.15))
        return out

    @staticmethod
    def _info(info: dict) -> dict:
        status = info["episode_status"]
        return {
            "reward_params": info["reward_params"],
            "episode_status": {s: status == s for s in _STATUS},
            "goal": None,
        }

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        obs, info = self._env.reset(seed=seed)
        self._last = None
        return self._observation(obs), self._info(info)

    def step(self, action):
        assert self.action_space.contains(action), f"Infeasible action. Action space does not contain {action}."
        if self._last is not None:
            # The package answers a step after the episode ended with that last step again.
            obs, terminated, truncated, info = self._last
            return obs, float(self.reward_function(info["reward_params"])), terminated, truncated, info
        act = np.asarray(action, dtype=np.float32) if self._continuous else int(action)
        obs, reward, terminated, truncated, info = self._env.step(act)
        obs, info = self._observation(obs), self._info(info)
        if terminated or truncated:
            self._last = (obs, terminated, truncated, info)
        return obs, reward, terminated, truncated, info

    def render(self, mode: str = "rgb_array"):
        """The last camera image, uint8 HWC, grey as RGB (stereo: both frames side by side)."""
        obs = self._env._buf.obs_dict(0)
        cams = [s for s in self.observation_space.spaces if "CAMERA" in s]
        if not cams:
            raise ValueError("render() needs a camera sensor in agent_config['sensor']")
        # Every channel is one grey frame: the two stereo eyes, or the front camera's luma.
        grey = np.hstack(list(obs[cams[-1]]))
        return np.stack([grey] * 3, axis=-1)

    def close(self, cache: Optional[bool] = None):
        self._last = None


def register() -> None:
    if "racer/DeepRacer-v0" not in gym.registry:
        gym.register(id="racer/DeepRacer-v0", entry_point="racer.deepracer:DeepRacerEnv")
