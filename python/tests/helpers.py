"""What several test files share: the tiny trainer config and loading an example script."""

import importlib.util
import pathlib

EXAMPLES = pathlib.Path(__file__).resolve().parents[2] / "examples" / "python"

#: A racer.Trainer experiment that iterates in a fraction of a second.
TINY = {
    "num_envs": 2,
    "threads": 1,
    "device": "cpu",
    "iterations": 4,
    # Small cameras: the policy sees the track, so different weights drive differently.
    "env": {"sensor": ["STEREO_CAMERAS"], "camera": {"width": 48, "height": 36, "hfov": 1.13, "pitch_deg": 15.0}},
    "ppo": {"rollout_steps": 64, "minibatch_size": 32, "epochs": 1},
}


def load_example(name: str):
    """examples/python/NAME.py as a module."""
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
