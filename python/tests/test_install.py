"""Install anywhere (issue 25): racer's wheels in a fresh venv, with this checkout out of reach.

The venv lives in a temporary directory and gets only the two wheels that
scripts/setup-python.sh built (copied out of target/), PyPI packages, and PyPI's torch from
the files scripts/setup-libtorch.sh already downloaded into .deps/wheels. Everything that
runs racer runs in a mount namespace where the checkout is covered by an empty tmpfs, so any
path into it (an rpath to .deps/torch, the build machine's libpython, a source file) fails to
resolve rather than being quietly used.

What it shows, in order:
1. the simulator wheel needs no torch: pip installs no torch and no CUDA library with it, and
   a gym episode, racer.VectorEnv, render(), reward functions (a callable, and a file that
   imports numpy) and gymnasium's env checker all work;
2. without the training part, racer.Trainer and the racer command say what to install;
3. with the training wheel but no torch, or a torch of another version, the error names the
   version needed and the command to install it;
4. with PyPI's torch: `racer --help`, `racer train` of a tiny experiment whose reward file
   imports numpy (from the venv's bin/, in the venv's Python), a reward file importing a
   module the venv lacks (the error names the module and the interpreter), one
   racer.Trainer iteration, and SB3's env checker.
"""

from __future__ import annotations

import glob
import json
import os
import pathlib
import shutil
import subprocess
import sys
import textwrap
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
WHEELS = ROOT / "target" / "wheels"
DOWNLOADED = ROOT / ".deps" / "wheels"

# torch's own pure-Python requirements (PyPI); its CUDA libraries come from .deps/wheels.
TORCH_PURE_DEPS = ["filelock", "setuptools>=77.0.3", "typing-extensions>=4.10.0", "sympy>=1.13.3", "networkx>=2.5.1", "jinja2", "fsspec>=0.8.5"]


def wheel(prefix: str) -> pathlib.Path:
    found = sorted(WHEELS.glob(f"{prefix}-*.whl"))
    assert found, f"no {prefix} wheel in {WHEELS}: run scripts/setup-python.sh"
    return found[-1]


def hide_checkout_prefix() -> list:
    """A command prefix that runs its command with ROOT covered by an empty tmpfs."""
    inner = f'mount -t tmpfs tmpfs "{ROOT}" && exec "$@"'
    flags = ["--mount"] if os.geteuid() == 0 else ["--map-root-user", "--mount"]
    prefix = ["unshare", *flags, "sh", "-c", inner, "sh"]
    probe = subprocess.run([*prefix, "sh", "-c", f'test ! -e "{ROOT}/Cargo.toml"'], capture_output=True, text=True)
    assert probe.returncode == 0, (
        "this test hides the checkout with `unshare --mount` (util-linux), which failed here: "
        f"{probe.stderr.strip()}"
    )
    return prefix


class FreshVenv:
    def __init__(self, where: pathlib.Path):
        self.dir = where / "venv"
        base = getattr(sys, "_base_executable", None) or shutil.which("python3")
        subprocess.run([base, "-m", "venv", str(self.dir)], check=True)
        self.python = str(self.dir / "bin" / "python")
        self.bin = self.dir / "bin"
        self.hide = hide_checkout_prefix()
        # Nothing from this session's environment that could point into the checkout.
        self.env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "LD_", "LIBTORCH", "RACER_", "VIRTUAL_ENV", "CARGO"))}
        self.env["PATH"] = f"{self.bin}:/usr/local/bin:/usr/bin:/bin"
        self.env["OMP_NUM_THREADS"] = "1"
        self.cwd = where

    def pip(self, *args: str) -> float:
        t = time.perf_counter()
        subprocess.run([self.python, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", *args], check=True, env=self.env)
        return time.perf_counter() - t

    def run(self, args: list, check: bool = True) -> subprocess.CompletedProcess:
        """Runs `args` with the checkout hidden."""
        p = subprocess.run([*self.hide, *args], capture_output=True, text=True, env=self.env, cwd=self.cwd)
        if check and p.returncode != 0:
            pytest.fail(f"{args} failed ({p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-5000:]}")
        return p

    def script(self, code: str, check: bool = True) -> subprocess.CompletedProcess:
        return self.run([self.python, "-c", textwrap.dedent(code)], check=check)

    def installed(self) -> set:
        out = subprocess.run([self.python, "-m", "pip", "list", "--format=json"], capture_output=True, text=True, check=True, env=self.env)
        return {p["name"].lower() for p in json.loads(out.stdout)}


def test_the_wheels_install_and_run_anywhere(tmp_path):
    sim_whl, train_whl = wheel("racer_deepracer"), wheel("racer_deepracer_train")
    # Only copies of the wheels leave the checkout.
    dist = tmp_path / "dist"
    dist.mkdir()
    for w in (sim_whl, train_whl):
        shutil.copy(w, dist)
    sim_whl, train_whl = dist / sim_whl.name, dist / train_whl.name
    v = FreshVenv(tmp_path)
    rewards = tmp_path / "rewards"
    rewards.mkdir()
    (rewards / "numpy_reward.py").write_text(
        textwrap.dedent(
            """
            import numpy as np

            def reward_function(params):
                # Centre-line reward with numpy, as DeepRacer users write them.
                half = 0.5 * params["track_width"]
                return float(np.clip(1.0 - params["distance_from_center"] / half, 1e-3, 1.0))
            """
        )
    )
    (rewards / "shapely_reward.py").write_text("import shapely\n\ndef reward_function(params):\n    return 1.0\n")

    # 1. The simulator wheel alone.
    seconds = v.pip(str(sim_whl))
    have = v.installed()
    assert "racer-deepracer" in have and "gymnasium" in have and "numpy" in have
    assert "torch" not in have, "the simulator wheel must not pull in torch"
    assert not [p for p in have if p.startswith("nvidia")], f"CUDA libraries were installed: {sorted(have)}"
    print(f"\nracer-deepracer wheel: {sim_whl.stat().st_size / 2**20:.1f} MiB, pip install (numpy, gymnasium from PyPI) {seconds:.1f} s")
    out = v.script(
        f"""
        import json, sys
        import gymnasium as gym
        import numpy as np
        import racer
        from gymnasium.utils.env_checker import check_env

        assert "{ROOT}" not in racer.__file__ and racer.__file__.startswith(sys.prefix), racer.__file__
        env = gym.make("racer/TimeTrial-v0", track="reInvent2019_wide", render_mode="rgb_array")
        obs, info = env.reset(seed=1)
        steps, done, ret = 0, False, 0.0
        while not done:
            obs, r, term, trunc, info = env.step(2)
            ret += r; steps += 1; done = term or trunc
        frame = env.render()
        assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0, frame.shape
        check_env(env.unwrapped, skip_render_check=False)

        calls = []
        def mine(params):
            calls.append(params["progress"])
            return 1.0
        e2 = racer.make(track="reInvent2019_wide", sensor=["LIDAR"], reward_function=mine)
        e2.reset(seed=0); e2.step(2); e2.step(2)
        assert len(calls) == 2, calls

        e3 = racer.make(track="reInvent2019_wide", sensor=["LIDAR"], reward_function="{rewards / 'numpy_reward.py'}")
        e3.reset(seed=0)
        _, r3, *_ = e3.step(2)
        assert 0.0 < r3 <= 1.0, r3

        envs = racer.VectorEnv(4, track="reInvent2019_wide", sensor=["LIDAR"])
        o, _ = envs.reset(seed=0)
        o, r, te, tr, _ = envs.step(np.full(4, 2))
        assert r.shape == (4,) and o["LIDAR"].shape[0] == 4

        try:
            racer.Trainer({{}})
            raise SystemExit("racer.Trainer worked without the training part")
        except ImportError as e:
            assert "racer-deepracer[train]" in str(e), e
        print(json.dumps({{"steps": steps, "return": ret}}))
        """
    )
    episode = json.loads(out.stdout.strip().splitlines()[-1])
    assert episode["steps"] > 10
    no_train = v.run([str(v.bin / "racer"), "--help"], check=False)
    assert no_train.returncode == 2 and "racer-deepracer[train]" in no_train.stderr, no_train.stderr

    # 2. The training wheel without torch, then with a torch of another version.
    v.pip("--no-deps", str(train_whl))
    reqs = v.script("from importlib.metadata import requires; print(requires('racer-deepracer-train'))").stdout
    assert "torch==2.13.0" in reqs and "racer-deepracer==0.1.0" in reqs, reqs
    missing = v.script("import racer; racer.Trainer({})", check=False)
    assert missing.returncode != 0 and "PyTorch 2.13.0" in missing.stderr and 'pip install "torch==2.13.0"' in missing.stderr, missing.stderr
    fake = tmp_path / "faketorch"
    (fake / "torch").mkdir(parents=True)
    (fake / "torch" / "__init__.py").write_text("__version__ = '2.1.0+cpu'\n")
    v.env["PYTHONPATH"] = str(fake)
    other = v.script("import racer; racer.Policy", check=False)
    del v.env["PYTHONPATH"]
    assert "built against PyTorch 2.13.0" in other.stderr and "2.1.0+cpu" in other.stderr, other.stderr

    # 3. PyPI's torch, from the files setup-libtorch.sh / setup-python.sh downloaded.
    local = sorted(glob.glob(str(DOWNLOADED / "*.whl")))
    assert any(os.path.basename(w).startswith("torch-2.13.0") for w in local), f"no torch wheel in {DOWNLOADED}"
    seconds = v.pip("--no-index", "--no-deps", *local)
    seconds += v.pip(*TORCH_PURE_DEPS)
    print(f"PyPI's torch 2.13.0 and its CUDA libraries from {DOWNLOADED}: pip install {seconds:.1f} s")

    usage = v.run([str(v.bin / "racer"), "--help"]).stdout
    assert "Usage: racer <COMMAND>" in usage and "pipeline" in usage and "export" in usage, usage
    exp = tmp_path / "tiny.toml"
    exp.write_text(
        textwrap.dedent(
            f"""
            name = "tiny"
            seed = 3
            num_envs = 2
            threads = 1
            device = "cpu"
            iterations = 1
            eval_interval = 1
            eval_episodes = 1
            env.world_name = "reInvent2019_wide"
            env.sensor = ["LIDAR"]
            env.reward_function = "{rewards / 'numpy_reward.py'}"
            ppo.rollout_steps = 32
            ppo.minibatch_size = 32
            ppo.epochs = 1
            """
        )
    )
    v.run([str(v.bin / "racer"), "train", str(exp), "--out", str(tmp_path / "run")])
    assert (tmp_path / "run" / "DONE").exists()
    rows = (tmp_path / "run" / "progress.csv").read_text().splitlines()
    assert len(rows) == 2, rows

    bad = exp.with_name("bad.toml")
    bad.write_text(exp.read_text().replace("numpy_reward.py", "shapely_reward.py").replace('"tiny"', '"bad"'))
    failed = v.run([str(v.bin / "racer"), "train", str(bad), "--out", str(tmp_path / "bad")], check=False)
    assert failed.returncode == 2, failed.stderr
    assert "No module named 'shapely'" in failed.stderr and v.python in failed.stderr, failed.stderr

    out = v.script(
        """
        import racer, torch
        t = racer.Trainer({"num_envs": 2, "threads": 1, "device": "cpu", "env": {"sensor": ["LIDAR"]},
                           "ppo": {"rollout_steps": 32, "minibatch_size": 32, "epochs": 1}})
        m = t.train_iteration()
        assert m["iteration"] == 1 and m["global_step"] == 32, m
        import racer_train
        print(racer_train.__file__)
        """
    )
    assert str(v.dir) in out.stdout

    # SB3's env checker (SB3 is a torch library; its other requirements from PyPI).
    v.pip("--no-deps", "stable-baselines3==2.9.2")
    v.pip("cloudpickle", "pandas", "matplotlib")
    v.script(
        """
        import racer
        from stable_baselines3.common.env_checker import check_env
        check_env(racer.make(track="reInvent2019_wide"), warn=True)
        """
    )


def test_the_version_pins_agree():
    """The torch the training wheel pins, checks for at import and is built against are one."""
    import re

    import racer_train

    libtorch = re.search(r"^TORCH_VERSION=(\S+)$", (ROOT / "scripts" / "setup-libtorch.sh").read_text(), re.M).group(1)
    train_meta = (ROOT / "python" / "train" / "pyproject.toml").read_text()
    sim_meta = (ROOT / "python" / "pyproject.toml").read_text()
    version = re.search(r'^version = "(\S+)"$', (ROOT / "Cargo.toml").read_text(), re.M).group(1)
    assert racer_train.TORCH_VERSION == libtorch
    assert f'"torch=={libtorch}"' in train_meta
    assert f'"racer-deepracer=={version}"' in train_meta
    assert f'"racer-deepracer-train=={version}"' in sim_meta
