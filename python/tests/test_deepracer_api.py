"""racer/DeepRacer-v0: the `deepracer` gym package's API (issue 25, item 5), and the seed's
flattened observation."""

import gymnasium as gym
import numpy as np
import pytest

import racer
from helpers import load_example
from racer.deepracer import DEFAULT_TRACK_CONFIG, default_reward_function

CONTINUOUS = {
    "action_space": {"steering_angle": {"high": 30, "low": -30}, "speed": {"high": 2, "low": 1}},
    "action_space_type": "continuous",
    "sensor": ["FRONT_FACING_CAMERA", "LIDAR"],
}
STATUS = {"lap_complete", "crashed", "reversed", "off_track", "immobilized", "time_up"}


def test_the_package_s_example_script_runs():
    script = load_example("deepracer_gym")
    results = script.rollout(episodes=2, seed=0)
    assert len(results) == 2
    for r in results:
        assert r["steps"] > 0 and 0.0 <= r["progress"] <= 100.0
        assert len(r["status"]) == 1 and r["status"][0] in STATUS, r
    flat = script.seed_observation()
    assert flat.shape == (64 + 2 * 120 * 160,) and flat.dtype == np.float32


def test_spaces_and_info_are_the_package_s():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("racer/DeepRacer-v0")
    space = env.observation_space
    assert set(space.spaces) == {"STEREO_CAMERAS", "LIDAR"}
    assert space["STEREO_CAMERAS"] == gym.spaces.Box(0, 255, (2, 120, 160), np.uint8)
    assert space["LIDAR"].shape == (64,) and space["LIDAR"].dtype == np.float32
    assert space["LIDAR"].low.min() == np.float32(0.15) and np.isinf(space["LIDAR"].high).all()
    assert env.action_space == gym.spaces.Discrete(5)
    check_env(env.unwrapped)

    cont = gym.make("racer/DeepRacer-v0", agent_config=CONTINUOUS)
    assert cont.action_space == gym.spaces.Box(-1, 1, (2,), np.float64)
    # The front camera is one grey channel, as the simapp's network and the car see it.
    assert cont.observation_space["FRONT_FACING_CAMERA"].shape == (1, 120, 160)
    check_env(cont.unwrapped)
    obs, info = cont.reset(seed=0)
    assert set(obs) == {"FRONT_FACING_CAMERA", "LIDAR"}
    # [-1, 1] is the bottom of the steering range and the top of the speed range.
    obs, reward, terminated, truncated, info = cont.step(np.array([-1.0, 1.0]))
    assert info["reward_params"]["steering_angle"] == pytest.approx(-30.0)
    assert info["reward_params"]["speed"] == pytest.approx(2.0)
    assert set(info) == {"reward_params", "episode_status", "goal"} and info["goal"] is None
    assert set(info["episode_status"]) == STATUS and not any(info["episode_status"].values())
    frame = cont.render()
    assert frame.shape == (120, 160, 3)
    assert (frame == obs["FRONT_FACING_CAMERA"][0][:, :, None]).all()
    assert env.reset(seed=0) and env.render().shape == (120, 320, 3)


def test_the_reward_is_the_function_of_reward_params_and_an_ended_episode_repeats():
    seen = []

    def reward_function(params):
        seen.append(params["steps"])
        return 0.5 * params["progress"]

    env = gym.make("racer/DeepRacer-v0", reward_function=reward_function, track_config={"CHANGE_START_POSITION": "false"})
    env.reset(seed=3)
    done, steps = False, 0
    while not done:
        obs, reward, terminated, truncated, info = env.step(0)  # 30 degrees left: the car circles
        assert reward == pytest.approx(0.5 * info["reward_params"]["progress"])
        done, steps = terminated or truncated, steps + 1
        assert steps < 500
    # A lap, crash, reversal or leaving the track terminates; the rest truncates.
    ended = [k for k, v in info["episode_status"].items() if v]
    assert len(ended) == 1 and terminated == (ended[0] in {"lap_complete", "crashed", "reversed", "off_track"}), ended
    again = env.step(2)
    assert again[2:4] == (terminated, truncated)
    assert np.array_equal(again[0]["LIDAR"], obs["LIDAR"]) and again[4]["reward_params"] == info["reward_params"]

    default = gym.make("racer/DeepRacer-v0")
    default.reset(seed=0)
    _, reward, _, _, info = default.step(2)
    assert reward == default_reward_function(info["reward_params"])


def test_track_config_strings_map_onto_racer_and_evaluation_keeps_only_the_counts():
    env = gym.make(
        "racer/DeepRacer-v0",
        track_config={"WORLD_NAME": "Vegas_track", "NUMBER_OF_OBSTACLES": "6", "RANDOMIZE_OBSTACLE_LOCATIONS": "false"},
    )
    cfg = env.unwrapped._env.config
    assert cfg["world_name"] == "Vegas_track" and cfg["number_of_obstacles"] == 6
    assert cfg["randomize_obstacle_locations"] is False and cfg["min_distance_between_obstacles"] == 16.0
    env.reset(seed=0)
    _, _, _, _, info = env.step(2)
    assert len(info["reward_params"]["objects_location"]) == 6

    bots = gym.make("racer/DeepRacer-v0", track_config={"NUMBER_OF_BOT_CARS": "3", "BOT_CAR_SPEED": "0.5"}, world_name="Monaco")
    cfg = bots.unwrapped._env.config
    assert (cfg["world_name"], cfg["number_of_bot_cars"], cfg["bot_car_speed"]) == ("Monaco", 3, 0.5)

    ev = gym.make(
        "racer/DeepRacer-v0",
        track_config={"NUMBER_OF_BOT_CARS": "3", "BOT_CAR_SPEED": "0.5", "WORLD_NAME": "Vegas_track"},
        world_name="Monaco",
        evaluation=True,
    )
    cfg = ev.unwrapped._env.config
    assert (cfg["world_name"], cfg["number_of_bot_cars"]) == ("Monaco", 3)
    assert cfg["bot_car_speed"] == float(DEFAULT_TRACK_CONFIG["BOT_CAR_SPEED"])


@pytest.mark.parametrize(
    "kwargs, names",
    [
        ({"track_config": {"IS_OBSTACLE_BOT_CAR": "true"}}, "IS_OBSTACLE_BOT_CAR"),
        ({"track_config": {"ENABLE_DOMAIN_RANDOMIZATION": "true"}}, "ENABLE_DOMAIN_RANDOMIZATION"),
        ({"track_config": {"MAX_RESETS_AFTER_CRASH": "5"}}, "MAX_RESETS_AFTER_CRASH"),
        ({"track_config": {"RACE_TYPE": "HEAD_TO_MODEL"}}, "RACE_TYPE"),
        ({"track_config": {"TRACK_SPEED": "1"}}, "TRACK_SPEED"),
        ({"track_config": {"NUMBER_OF_OBSTACLES": "six"}}, "NUMBER_OF_OBSTACLES"),
        ({"track_config": {"IS_LANE_CHANGE": "maybe"}}, "IS_LANE_CHANGE"),
        ({"track_config": {"WORLD_NAME": "Nowhere"}}, "WORLD_NAME"),
        ({"agent_config": {"sensor": ["SECTOR_LIDAR"]}}, "SECTOR_LIDAR"),
        ({"agent_config": {"sensor": ["LIDAR"]}}, "LIDAR cannot be the only sensor"),
        ({"agent_config": {"sensor": ["STEREO_CAMERAS", "FRONT_FACING_CAMERA"]}}, "at most one camera"),
        # The package's shallow merge: a continuous space without its type stays "discrete".
        ({"agent_config": {"action_space": CONTINUOUS["action_space"]}}, "action_space_type is discrete"),
    ],
)
def test_what_racer_cannot_honour_is_refused_by_name(kwargs, names):
    with pytest.raises(ValueError, match=names):
        gym.make("racer/DeepRacer-v0", **kwargs)


def test_container_arguments_are_accepted_and_others_refused():
    gym.make("racer/DeepRacer-v0", cpus=3, memory="6g", cache=True, manage_container=True, port=8888).close()
    with pytest.raises(TypeError, match="speed_limit"):
        gym.make("racer/DeepRacer-v0", speed_limit=2)


def test_seeded_resets_repeat():
    env = gym.make("racer/DeepRacer-v0", track_config={"NUMBER_OF_OBSTACLES": "6"})

    def run(seed):
        env.reset(seed=seed)
        steps = [env.step(i % 5)[4]["reward_params"] for i in range(20)]
        return [(p["x"], p["y"], p["objects_location"]) for p in steps]

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_seed_observation_is_lidar_then_the_stereo_pair():
    env = racer.SeedObservation(racer.make(track="reInvent2019_wide"))
    assert env.observation_space.shape == (38464,) and env.observation_space.dtype == np.float32
    flat, _ = env.reset(seed=0)
    raw = env.unwrapped._buf.obs_dict(0)
    assert np.array_equal(flat[:64], raw["LIDAR"])
    assert np.array_equal(flat[64:], raw["STEREO_CAMERAS"].astype(np.float32).ravel())
    assert env.observation_space.contains(flat)
    with pytest.raises(TypeError):
        racer.SeedObservation(gym.make("CartPole-v1"))
