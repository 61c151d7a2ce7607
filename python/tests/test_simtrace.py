"""Training sim-traces (issue 26, item 2): a racer stage read by deepracer-utils, the log tool
the DeepRacer community analyses DRfC runs with, through its own loader."""

import os
import subprocess
import textwrap

import pandas as pd
import pytest


def test_deepracer_utils_loads_a_racer_stage(racer_bin, tmp_path):
    logs = pytest.importorskip("deepracer.logs")
    exp = tmp_path / "tiny.toml"
    exp.write_text(
        textwrap.dedent(
            """
            name = "tiny"
            seed = 1
            num_envs = 2
            threads = 1
            device = "cpu"
            iterations = 3
            eval_episodes = 0
            checkpoint_interval = 2
            env.sensor = ["LIDAR"]
            ppo.rollout_steps = 512
            ppo.minibatch_size = 256
            ppo.epochs = 1
            """
        )
    )
    run = tmp_path / "run"
    subprocess.run([racer_bin, "train", str(exp), "--out", str(run)], check=True, capture_output=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    files = sorted((run / "training-simtrace").glob("*-iteration.csv"))
    assert [f.name for f in files] == ["0-iteration.csv", "1-iteration.csv", "2-iteration.csv"]
    ours = pd.concat([pd.read_csv(f) for f in files])

    log = logs.DeepRacerLog(model_folder=str(run))
    log.load_training_trace()
    df = log.dataframe()
    assert sorted(df["iteration"].unique()) == [0, 1, 2]
    assert len(df) == len(ours)
    # model/model_metadata.json is read as DRfC's: the paper's five actions.
    assert len(log.action_space()) == 5

    agg = logs.AnalysisUtils.simulation_agg(df)
    episodes = ours.groupby("episode")
    assert len(agg) == episodes.ngroups > 3
    assert sorted(agg["episode"]) == sorted(episodes.groups)
    for _, row in agg.iterrows():
        e = episodes.get_group(row["episode"])
        assert row["steps"] == len(e)
        assert row["progress"] == pytest.approx(e["progress"].max())
        # The time of an episode: its steps after the prepare row, 1/15 s each.
        assert row["time"] == pytest.approx((len(e) - 1) / 15.0, abs=1e-3)
    assert ((ours["episode_status"] == "prepare") == (ours["steps"] == 1)).all()
