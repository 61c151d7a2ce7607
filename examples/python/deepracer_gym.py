"""A script written for the `deepracer` gym package (PyPI 0.1.4), run on racer.

    .deps/venv/bin/python examples/python/deepracer_gym.py [--episodes 3]

It is the package's own getting-started rollout with its configuring example's agent and
track config, and two lines changed: `import deepracer` is `import racer`, and the id
"deepracer-v0" is "racer/DeepRacer-v0". The package starts a Gazebo container per env
(about 3 CPUs, 6 GB and a minute to boot); racer needs none, so `cpus`, `memory` and
`cache` are accepted and do nothing. At the end `racer.SeedObservation` shows the seed
paper's flat observation (LiDAR first, 38 464 values) for the default agent.
"""
import argparse

import gymnasium as gym
import numpy as np

import racer  # was: import deepracer  (registers the env in gym)

agent_config = {
    "action_space": {
        "steering_angle": {"high": 30, "low": -30},
        "speed": {"high": 2, "low": 1},
    },
    "action_space_type": "continuous",
    "sensor": ["FRONT_FACING_CAMERA", "LIDAR"],
}

track_config = {
    "WORLD_NAME": "reInvent2019_track",
    "NUMBER_OF_OBSTACLES": "3",
    "RANDOMIZE_OBSTACLE_LOCATIONS": "true",
}


def reward_function(params):
    """Stay on the track, faster is better."""
    if not params["all_wheels_on_track"]:
        return 1e-3
    return float(params["speed"] / 2.0)


def rollout(episodes: int, seed: int = 0) -> list:
    env = gym.make(
        "racer/DeepRacer-v0",  # was: "deepracer-v0"
        agent_config=agent_config,
        track_config=track_config,
        reward_function=reward_function,
        cpus=3,
        memory="6g",
        cache=True,
    )
    env.action_space.seed(seed)
    results = []
    observation, info = env.reset(seed=seed)
    for _ in range(episodes):
        total_reward = 0.0
        episode_over = False
        steps = 0
        while not episode_over:
            observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
            total_reward += reward
            steps += 1
            episode_over = terminated or truncated
        status = [k for k, v in info["episode_status"].items() if v]
        results.append({"reward": total_reward, "steps": steps, "progress": info["reward_params"]["progress"], "status": status})
        print(f"Episode finished! Total reward: {total_reward:.2f} ({steps} steps, "
              f"{info['reward_params']['progress']:.1f} % of the lap, {', '.join(status)})")
        observation, info = env.reset()
    env.close()
    return results


def seed_observation() -> np.ndarray:
    env = racer.SeedObservation(gym.make("racer/DeepRacer-v0"))
    flat, _ = env.reset(seed=0)
    print(f"The seed's observation: {flat.shape[0]} float32 values, LiDAR first ({flat[:3]} ...)")
    return flat


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    args = parser.parse_args()
    rollout(args.episodes)
    seed_observation()
