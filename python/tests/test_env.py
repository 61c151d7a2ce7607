"""The gymnasium environments: the checkers, seeding, autoreset, params, reward functions."""

import json
import math
import subprocess
import warnings

import gymnasium as gym
import numpy as np
import pytest

import racer

LIDAR = {"sensor": ["LIDAR"]}


def test_gymnasium_check_env_passes_for_cameras_and_lidar():
    from gymnasium.utils.env_checker import check_env

    for env_id, kwargs in (("racer/TimeTrial-v0", {}), ("racer/TimeTrial-v0", LIDAR), ("racer/HeadToBot-v0", {})):
        env = gym.make(env_id, **kwargs).unwrapped
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # any checker warning fails the test
            check_env(env, skip_render_check=False)


def test_registered_ids_and_spaces():
    env = gym.make("racer/TimeTrial-v0", track="Vegas_track", render_mode="rgb_array")
    obs_space = env.observation_space
    assert set(obs_space.spaces) == {"STEREO_CAMERAS", "LIDAR"}
    cam, lidar = obs_space["STEREO_CAMERAS"], obs_space["LIDAR"]
    assert (cam.shape, cam.dtype, cam.low.min(), cam.high.max()) == ((2, 120, 160), np.uint8, 0, 255)
    assert (lidar.shape, lidar.dtype) == ((64,), np.float32)
    assert math.isclose(lidar.low.min(), 0.15, rel_tol=1e-6) and lidar.high.max() == 1.0
    assert env.action_space == gym.spaces.Discrete(5)
    obs, info = env.reset(seed=1)
    assert info["episode_status"] == "prepare" and info["reward_params"]["steps"] == 1.0
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    oa = gym.make("racer/ObjectAvoidance-v0", **LIDAR).unwrapped
    assert oa.config["number_of_obstacles"] == 6 and oa.config["reward_function"] == "object_avoidance"
    h2b = gym.make("racer/HeadToBot-v0", **LIDAR).unwrapped
    assert h2b.config["number_of_bot_cars"] == 3
    cont = racer.make(
        action_space={"steering_angle": {"low": -30.0, "high": 30.0}, "speed": {"low": 0.5, "high": 1.0}}, **LIDAR
    )
    assert isinstance(cont.action_space, gym.spaces.Box) and cont.action_space.shape == (2,)


def test_stable_baselines3_check_env_has_no_warnings_that_matter():
    from stable_baselines3.common.env_checker import check_env

    for kwargs in ({}, LIDAR):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(racer.make(**kwargs), warn=True)
        # SB3 notes that a 2-channel image is not one it would normalise for a CNN; the
        # stereo pair is 2 channels by design (DeepRacer's STEREO_CAMERAS).
        serious = [w for w in caught if "channel" not in str(w.message).lower()]
        assert serious == [], [str(w.message) for w in serious]


def rollout(env, seed, steps=120):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(7)
    trace = [obs["LIDAR"].tolist()]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(int(rng.integers(5)))
        trace.append((r, term, trunc, info["reward_params"]["x"]))
        if term or trunc:
            obs, _ = env.reset()
    return trace


def test_same_seed_same_episodes_whatever_ran_before():
    # Object avoidance: the seed places the boxes.
    a, b = racer.make("object_avoidance", **LIDAR), racer.make("object_avoidance", **LIDAR)
    first = rollout(a, seed=5)
    rollout(b, seed=99)  # b runs other episodes first: its start position moved on
    assert rollout(b, seed=5) == first == rollout(a, seed=5)
    assert rollout(a, seed=6) != first


def test_vector_env_same_step_autoreset():
    n = 4
    envs = racer.VectorEnv(n)  # cameras: the last frame and the new start's always differ
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, _ = envs.reset(seed=3)
    assert obs["LIDAR"].shape == (n, 64)
    ended = 0
    rng = np.random.default_rng(0)
    for _ in range(400):
        obs, rew, term, trunc, info = envs.step(rng.integers(0, 5, n))
        done = term | trunc
        if not done.any():
            assert info == {}
            continue
        assert np.array_equal(info["_final_obs"], done) and np.array_equal(info["_final_info"], done)
        for i in np.flatnonzero(done):
            ended += 1
            # The returned obs is the new episode's first; the last one is in info.
            assert not np.array_equal(info["final_obs"][i]["STEREO_CAMERAS"], obs["STEREO_CAMERAS"][i])
            assert envs.params(i)["steps"] == 1.0  # already reset, in the same step
            final = info["final_info"]  # a dict of per-env arrays, as SyncVectorEnv gives
            assert final["episode"]["l"][i] > 1 and 0.0 <= final["progress"][i] <= 100.0
    assert ended > 0


def test_vector_env_matches_single_envs_step_for_step():
    """Env i of a vector is the same car as a single env: same dynamics, same rewards."""
    envs = racer.VectorEnv(2, **LIDAR, change_start_position=False, alternate_driving_direction=False)
    single = racer.make(**LIDAR, change_start_position=False, alternate_driving_direction=False)
    envs.reset(seed=1)
    single.reset(seed=1)
    for k in range(60):
        a = k % 5
        obs, rew, term, trunc, _ = envs.step(np.array([a, a]))
        o1, r1, t1, u1, _ = single.step(a)
        assert rew[0] == rew[1] == np.float32(r1)
        assert np.array_equal(obs["LIDAR"][0], o1["LIDAR"])
        if term[0] or trunc[0]:
            break


def probe_cli(racer_bin, poses, track="reInvent2019_wide"):
    text = "\n".join(f"{x},{y},{h}" for x, y, h in poses)
    out = subprocess.run([racer_bin, "probe", "--track", track], input=text, capture_output=True, text=True, check=True)
    return [json.loads(line) for line in out.stdout.splitlines()]


def as_json(v):
    return json.loads(json.dumps(v))


def test_reward_params_are_racer_probe_s(racer_bin):
    env = racer.make(**LIDAR, change_start_position=False, alternate_driving_direction=False)
    env.reset(seed=0)
    centre, _, _ = env.unwrapped._sim.track_lines(0)
    rng = np.random.default_rng(11)
    poses = []
    for _ in range(40):
        x, y = centre[int(rng.integers(len(centre)))]
        poses.append((x + rng.normal(0, 0.3), y + rng.normal(0, 0.3), rng.uniform(-180, 180)))
    want = probe_cli(racer_bin, poses)
    for pose, w in zip(poses, want):
        got = env.unwrapped.probe(*pose)
        assert set(got) == set(w)
        assert as_json(got) == w, pose
        assert isinstance(got["closest_waypoints"], list) and all(type(i) is int for i in got["closest_waypoints"])
        assert isinstance(got["waypoints"][0], tuple) and type(got["all_wheels_on_track"]) is bool


def test_a_python_callable_is_the_reward():
    seen = []

    def reward_function(params):
        seen.append(params["steps"])
        return params["progress"] / 100.0

    env = racer.make(reward_function=reward_function, **LIDAR)
    env.reset(seed=2)
    for _ in range(10):
        _, r, term, trunc, info = env.step(2)
        assert r == pytest.approx(info["reward_params"]["progress"] / 100.0, rel=1e-6)
    assert seen == [float(s) for s in range(2, 12)]


def test_a_failing_callable_says_where(examples):
    def reward_function(params):
        if params["steps"] > 5:
            raise KeyError("speed_limit")
        return 1.0

    env = racer.make(reward_function=reward_function, **LIDAR)
    env.reset(seed=0)
    with pytest.raises(RuntimeError) as e:
        for _ in range(10):
            env.step(0)
    msg = str(e.value)
    for want in ("KeyError: 'speed_limit'", "Traceback", "reInvent2019_wide", "step 6", "params: {"):
        assert want in msg, msg


def test_a_reward_file_equals_its_builtin_twin(examples):
    path = str(examples / "rewards" / "follow_center_line.py")
    py = racer.make(reward_function=None, config={"reward_function": path, **LIDAR})
    rust = racer.make(config={"reward_function": "follow_center_line", **LIDAR})
    rng = np.random.default_rng(4)
    py.reset(seed=8)
    rust.reset(seed=8)
    for _ in range(200):
        a = int(rng.integers(5))
        _, r1, t1, u1, _ = py.step(a)
        _, r2, t2, u2, _ = rust.step(a)
        assert (r1, t1, u1) == (r2, t2, u2)
        if t1 or u1:
            py.reset()
            rust.reset()


def test_config_errors_name_the_key():
    with pytest.raises(ValueError, match="world_name"):
        racer.make(track="no_such_track")
    with pytest.raises(ValueError, match="reward_function"):
        racer.make(config={"reward_function": "fast"})
    with pytest.raises(ValueError, match="race_type"):
        racer.make(race_type="drag_race")


def test_reward_function_as_a_file_path_works_as_in_toml_and_a_wrong_type_is_refused(tmp_path, monkeypatch):
    # The `[env]` key's own form: a .py path (here relative to the working directory).
    (tmp_path / "my_reward.py").write_text("def reward_function(params):\n    return 0.25\n")
    monkeypatch.chdir(tmp_path)
    env = gym.make("racer/TimeTrial-v0", reward_function="my_reward.py", **LIDAR)
    env.reset(seed=0)
    _, reward, *_ = env.step(2)
    assert reward == pytest.approx(0.25)
    assert env.unwrapped.config["reward_function"] == str(tmp_path / "my_reward.py")
    # A built-in reward by name, as in TOML.
    vec = racer.VectorEnv(num_envs=2, reward_function="head_to_bot", **LIDAR)
    assert vec.config["reward_function"] == "head_to_bot"
    # Refused when the env is made, not at the first step.
    with pytest.raises(TypeError, match="reward_function must be a callable"):
        gym.make("racer/TimeTrial-v0", reward_function=42, **LIDAR)
    with pytest.raises(FileNotFoundError, match="no_such_reward.py"):
        gym.make("racer/TimeTrial-v0", reward_function="no_such_reward.py", **LIDAR)


def test_a_vector_env_splits_its_envs_over_extra_world_names():
    # `env.extra_world_names` trains on several tracks in `racer train`; the Python vector
    # env must drive them too, not only `world_name`.
    vec = racer.VectorEnv(num_envs=2, track="reInvent2019_wide", extra_world_names=["Vegas_track"], **LIDAR)
    vec.reset(seed=0)
    vec.step(np.full(2, 2, dtype=np.int64))
    lengths = [vec.params(i)["track_length"] for i in range(2)]
    single = racer.VectorEnv(num_envs=2, track="Vegas_track", **LIDAR)
    single.reset(seed=0)
    single.step(np.full(2, 2, dtype=np.int64))
    wide = racer.VectorEnv(num_envs=1, track="reInvent2019_wide", **LIDAR)
    wide.reset(seed=0)
    wide.step(np.full(1, 2, dtype=np.int64))
    assert lengths[0] == pytest.approx(wide.params(0)["track_length"])
    assert lengths[1] == pytest.approx(single.params(0)["track_length"])
    assert lengths[0] != pytest.approx(lengths[1])


def test_race_types_come_from_the_simulator():
    assert list(racer.env.RACE_TYPES) == ["time_trial", "object_avoidance", "head_to_bot"]
    assert racer.env.RACE_TYPES["object_avoidance"]["number_of_obstacles"] == 6
    assert racer.env.RACE_TYPES["head_to_bot"]["number_of_bot_cars"] == 3


def test_a_reward_outside_the_simapps_range_stops_the_step_as_the_simapp_does():
    env = gym.make("racer/TimeTrial-v0", reward_function=lambda params: 2e5, **LIDAR)
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match=r"out of range: 200000.*\[-1e5, 1e5\][\s\S]*params:"):
        env.step(2)
