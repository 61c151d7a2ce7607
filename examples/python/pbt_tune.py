"""Population based training over racer's own PPO with Ray Tune.

    .deps/venv/bin/python examples/python/pbt_tune.py [--population 4] [--iterations 60]

Each trial is a `racer.Trainer` (Rust PPO on Rust envs). Every `--interval` iterations the
worse quarter of the population copies the checkpoint of a better trial (exploit) and
perturbs its learning rate, entropy coefficient and clip range (explore), as in Jaderberg
et al. (2017), the future work the paper names.

The same script runs on one machine (`ray.init()`) or, unchanged, on a Ray cluster:
start the head with `ray start --head`, each worker with `ray start --address=HEAD:6379`
(every node needs racer installed: `pip install "racer-deepracer[train]"`, and the cluster's
token from `ray get-auth-token --generate` in ~/.ray/auth_token), then run this
script on the head with `RAY_ADDRESS=auto` (`ray.init()` then connects to the cluster) and a
`--storage` every node can reach. Each result row names the node that ran it (`node_id`)
and, after a checkpoint was loaded, which trial and node wrote it (`loaded_from`), so a run
shows its trials moving across nodes.
"""
import argparse
import json
import os
import pathlib
import tempfile
from typing import Optional

import ray
from ray import tune
from ray.tune.schedulers import PopulationBasedTraining

import racer

#: The experiment every trial trains: a small-camera time trial that learns in minutes.
BASE = {
    "seed": 0,
    "num_envs": 4,
    "threads": 1,
    "device": "cpu",
    "env": {
        "world_name": "reInvent2019_wide",
        "sensor": ["STEREO_CAMERAS"],
        "camera": {"width": 48, "height": 36, "hfov": 1.13, "pitch_deg": 15.0},
    },
    "ppo": {"rollout_steps": 256, "minibatch_size": 128, "epochs": 4, "anneal_lr": False},
}

#: The hyperparameters PBT explores (`[ppo]` keys).
MUTATED = ("learning_rate", "ent_coef", "clip_range")


class RacerTrainable(tune.Trainable):
    """A Tune trainable over `racer.Trainer`; checkpoints are racer checkpoints."""

    def setup(self, config):
        base = json.loads(json.dumps(config.get("base", BASE)))
        base["seed"] = int(config.get("seed", 0))
        base["ppo"].update({k: config[k] for k in MUTATED if k in config})
        self.trainer = racer.Trainer(base)
        self.restores = 0  # exploit steps this trial took (checkpoints it loaded)
        self.node_id = ray.get_runtime_context().get_node_id()
        self.loaded_from = ""  # "trial@node" of the checkpoint loaded since the last step

    def step(self):
        m = self.trainer.train_iteration()
        result = {
            "ep_rew_mean": m.get("rollout/ep_rew_mean", 0.0),
            "progress": m.get("race/progress", 0.0),
            "learning_rate": self.trainer.hyperparameters["learning_rate"],
            "restores": self.restores,
            "node_id": self.node_id,
            "loaded_from": self.loaded_from,
            "racer_module": racer.__file__,
        }
        self.loaded_from = ""
        return result

    def save_checkpoint(self, checkpoint_dir):
        self.trainer.save(checkpoint_dir)
        # Provenance for the cluster test: which trial on which node wrote it.
        pathlib.Path(checkpoint_dir, "written_by.json").write_text(json.dumps({"trial": self.trial_id, "node": self.node_id}))

    def load_checkpoint(self, checkpoint_dir):
        written = pathlib.Path(checkpoint_dir, "written_by.json")
        if written.exists():
            w = json.loads(written.read_text())
            self.loaded_from = f"{w['trial']}@{w['node']}"
        self.trainer.restore(checkpoint_dir)
        # The checkpoint carries its own trial's hyperparameters; keep this trial's
        # (already perturbed by PBT's explore step).
        self.trainer.set_hyperparameters(**{k: self.config[k] for k in MUTATED if k in self.config})
        self.restores += 1

    def reset_config(self, new_config):
        self.trainer.set_hyperparameters(**{k: new_config[k] for k in MUTATED if k in new_config})
        self.config = new_config
        return True


def run(
    population: int,
    iterations: int,
    interval: int,
    storage: str,
    base: dict = BASE,
    synch: bool = False,
    quantile_fraction: Optional[float] = None,
    reuse_actors: bool = True,
):
    """Runs PBT. `synch` makes every trial wait for the others at each perturbation point
    (Tune's synchronous PBT): slower on a busy cluster, but every interval then exploits.
    `quantile_fraction`: the share of trials that exploit at each point (default a quarter,
    half for fewer than 4 trials). `reuse_actors=False` starts a fresh actor for every
    trial it resumes, which Ray may place on any node."""
    if quantile_fraction is None:
        quantile_fraction = 0.5 if population < 4 else 0.25
    pbt = PopulationBasedTraining(
        time_attr="training_iteration",
        perturbation_interval=interval,
        hyperparam_mutations={
            "learning_rate": tune.loguniform(1e-4, 1e-3),
            "ent_coef": tune.uniform(0.0, 0.02),
            "clip_range": tune.uniform(0.1, 0.3),
        },
        quantile_fraction=quantile_fraction,
        synch=synch,
    )
    tuner = tune.Tuner(
        tune.with_resources(RacerTrainable, {"cpu": 1}),
        param_space={
            "base": base,
            "seed": tune.grid_search(list(range(population))),
            "learning_rate": 3e-4,
            "ent_coef": 0.01,
            "clip_range": 0.2,
        },
        tune_config=tune.TuneConfig(scheduler=pbt, metric="ep_rew_mean", mode="max", reuse_actors=reuse_actors),
        run_config=tune.RunConfig(
            name="racer_pbt",
            storage_path=storage,
            stop={"training_iteration": iterations},
            checkpoint_config=tune.CheckpointConfig(checkpoint_frequency=interval, num_to_keep=4),
            verbose=0,
        ),
    )
    return tuner.fit()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--population", type=int, default=4)
    ap.add_argument("--iterations", type=int, default=60)
    ap.add_argument("--interval", type=int, default=10)
    ap.add_argument("--storage", default=os.path.abspath("runs/pbt"))
    a = ap.parse_args()
    ray.init()  # RAY_ADDRESS=auto connects to a running cluster instead
    results = run(a.population, a.iterations, a.interval, a.storage)
    best = results.get_best_result()
    print(f"best trial: ep_rew_mean {best.metrics['ep_rew_mean']:.1f}, config {best.config}")


if __name__ == "__main__":
    main()
