"""Training and evaluation sim-traces (issue 26, item 2): a racer stage and a `racer eval`
read by deepracer-utils, the log tool the DeepRacer community analyses DRfC runs with,
through its own loader."""

import json
import math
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


def test_deepracer_utils_loads_a_racer_evaluation(racer_bin, tmp_path):
    """`racer eval` on two tracks: deepracer-utils' `load_evaluation_trace` and the evaluation
    notebook's `simulation_agg(df, "stream", is_eval=True)` give back results.json's episodes.
    One action (3° left at 1.5 m/s) laps a circle of radius 3 m every time and leaves
    reInvent2019_wide every time, so both kinds of episode are there in about a second."""
    logs = pytest.importorskip("deepracer.logs")
    circle = tmp_path / "circle.csv"
    with circle.open("w") as f:
        for i in range(61):
            c, s = math.cos(2 * math.pi * i / 60), math.sin(2 * math.pi * i / 60)
            f.write(f"{3 * c},{3 * s},{c},{s},{5 * c},{5 * s}\n")
    exp = tmp_path / "circling.toml"
    exp.write_text(
        textwrap.dedent(
            f"""
            name = "circling"
            num_envs = 2
            threads = 1
            device = "cpu"
            iterations = 1
            eval_episodes = 0
            checkpoint_interval = 1
            env.sensor = ["LIDAR"]
            env.world_name = "{circle}"
            env.action_space = [{{ steering_angle = 3.0, speed = 1.5 }}]
            ppo.rollout_steps = 64
            ppo.minibatch_size = 32
            ppo.epochs = 1
            """
        )
    )
    run = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([racer_bin, "train", str(exp), "--out", str(run)], check=True, capture_output=True, env=env)
    ck = run / "checkpoints" / "iter_000001.json"
    tracks = f"{circle},reInvent2019_wide"
    subprocess.run([racer_bin, "eval", str(ck), "--track", tracks, "--episodes", "3"], check=True, capture_output=True, env=env)
    out = run / "checkpoints" / "iter_000001_eval"  # the default --out
    results = json.loads((out / "results.json").read_text())

    log = logs.DeepRacerLog(model_folder=str(out))
    log.load_evaluation_trace()
    df = log.dataframe()
    assert log.action_space() == [{"steering_angle": 3.0, "speed": 1.5}]
    streams = sorted(df["stream"].unique())
    assert len(streams) == 2
    # Each stream's folder says which cell it is; the streams sort in evaluation order.
    track_of = {st: json.loads((out / f"evaluation-{st}" / "racer-evaluation.json").read_text())["track"] for st in streams}
    assert [track_of[st] for st in streams] == [c["track"] for c in results["cells"]]

    agg = logs.AnalysisUtils.simulation_agg(df, "stream", is_eval=True)
    for st in streams:
        cell = next(c for c in results["cells"] if c["track"] == track_of[st])
        episodes = cell["episodes"]
        ours = agg[agg["stream"] == st].sort_values("episode")
        assert list(ours["episode"]) == list(range(len(episodes)))
        rows = df[df["stream"] == st]
        for (_, a), e in zip(ours.iterrows(), episodes):
            trial = rows[rows["episode"] == a["episode"]].sort_values("steps")
            last = trial.iloc[-1]
            assert a["steps"] == e["steps"] == len(trial)
            assert a["complete"] == int(e["completed"])
            assert last["progress"] == pytest.approx(e["progress"], abs=1e-4)
            assert last["episode_status"] == e["status"] and bool(last["done"])
            assert a["off_track"] == int(e["status"] == "off_track")
            # The notebook's time: the last tstamp minus the prepare row's.
            assert a["time"] == pytest.approx((e["steps"] - 1) / 15.0, abs=2e-3)
            if e["completed"]:
                assert a["time"] == pytest.approx(e["lap_time"], abs=2e-3)
    assert sum(a for a in agg["complete"]) == sum(e["completed"] for c in results["cells"] for e in c["episodes"]) == 3
