"""`racer export`: TensorFlow, onnxruntime and OpenVINO (the car's path) run the exported
model and act as racer's own network does, on 100 observations from the simulator."""

import json
import subprocess
import tarfile

import numpy as np
import pytest

import racer

MODELS = {
    # The paper's network: stereo cameras + LiDAR, the five discrete actions.
    "paper": {"sensor": ["STEREO_CAMERAS", "LIDAR"]},
    # The single front camera, discrete: the car feeds it one grey channel, [1, 120, 160, 1].
    "front": {"sensor": ["FRONT_FACING_CAMERA"]},
    # A continuous action space on the paper's sensors.
    "continuous": {
        "sensor": ["STEREO_CAMERAS", "LIDAR"],
        "action_space": {"steering_angle": {"low": -30.0, "high": 30.0}, "speed": {"low": 0.5, "high": 2.0}},
    },
}
PREFIX = "main_level/agent/main/online/network_0"
OUTPUT = "main_level/agent/main/online/network_1/ppo_head_0/policy"
# What the car feeds each sensor's input (NHWC images): the stereo pair as two grey channels,
# the front camera as one (aws-deepracer-inference-pkg image_process.cpp converts the frame
# to grey; webserver-pkg constants.py MODEL_CHANNELS = 1), LiDAR as its 64 ranges.
CAR_INPUTS = {
    "STEREO_CAMERAS": [1, 120, 160, 2],
    "FRONT_FACING_CAMERA": [1, 120, 160, 1],
    "LIDAR": [1, 64],
}


def checkpoint(tmp_path, env):
    t = racer.Trainer(
        {"num_envs": 2, "threads": 1, "device": "cpu", "iterations": 2, "env": env,
         "ppo": {"rollout_steps": 64, "minibatch_size": 32, "epochs": 1, "learning_rate": 1e-3}}
    )
    for _ in range(2):
        t.train_iteration()
    return t.save(tmp_path / "ck")


def observations(env_cfg, n=100):
    env = racer.make(**env_cfg)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    out = []
    while len(out) < n:
        out.append(obs)
        obs, _, term, trunc, _ = env.step(env.action_space.sample() if env_cfg.get("action_space") else int(rng.integers(5)))
        if term or trunc:
            obs, _ = env.reset()
    return out


def feeds(obs):
    """The car's inputs: NHWC float 0–255 images, [1, 64] LiDAR."""
    f = {}
    for k, v in obs.items():
        if v.dtype == np.uint8:
            f[f"{PREFIX}/{k}/{k}"] = v.transpose(1, 2, 0)[None].astype(np.float32)
        else:
            f[f"{PREFIX}/{k}/{k}"] = v[None].astype(np.float32)
        assert list(f[f"{PREFIX}/{k}/{k}"].shape) == CAR_INPUTS[k], (k, f[f"{PREFIX}/{k}/{k}"].shape)
    return f


@pytest.mark.parametrize("name", list(MODELS))
def test_exported_models_act_as_racer_does(tmp_path, racer_bin, name):
    env_cfg = MODELS[name]
    ck = checkpoint(tmp_path, env_cfg)
    out = tmp_path / "model"
    subprocess.run([racer_bin, "export", ck, "--out", str(out)], check=True, capture_output=True, text=True)
    meta = json.loads((out / "model_metadata.json").read_text())
    assert meta["sensor"] == env_cfg["sensor"] and meta["training_algorithm"] == "clipped_ppo"
    assert ("lidar_config" in meta) == ("LIDAR" in env_cfg["sensor"])
    with tarfile.open(tmp_path / "model.tar.gz") as tar:
        assert sorted(tar.getnames()) == ["agent/model.pb", "model_metadata.json"]

    obs = observations(env_cfg)
    batch = {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    want = racer.Policy(ck).actor_output(batch)
    discrete = "action_space" not in env_cfg

    import tensorflow as tf

    graph_def = tf.compat.v1.GraphDef()
    graph_def.ParseFromString((out / "agent" / "model.pb").read_bytes())
    graph = tf.Graph()
    with graph.as_default():
        tf.compat.v1.import_graph_def(graph_def, name="")
    # Each input placeholder is what the car feeds (a front camera: one grey channel).
    for k in env_cfg["sensor"]:
        assert graph.get_tensor_by_name(f"{PREFIX}/{k}/{k}:0").shape.as_list() == CAR_INPUTS[k], k
    with tf.compat.v1.Session(graph=graph) as sess:
        got_tf = np.concatenate([sess.run(f"{OUTPUT}:0", {f"{k}:0": v for k, v in feeds(o).items()}) for o in obs])

    import onnxruntime as ort

    sess = ort.InferenceSession(str(out / "model.onnx"), providers=["CPUExecutionProvider"])
    assert {i.name: i.shape for i in sess.get_inputs()} == {f"{PREFIX}/{k}/{k}": CAR_INPUTS[k] for k in env_cfg["sensor"]}
    got_onnx = np.concatenate([sess.run([OUTPUT], feeds(o))[0] for o in obs])

    for got in (got_tf, got_onnx):
        print(f"{name}: max |diff| {np.abs(got - want).max():.2e}")
        assert got.shape == want.shape
        # fp32 round-off between libtorch's kernels and TensorFlow's / onnxruntime's over a
        # 38 464-input CNN: within 1e-4 on the AVX2 EPYC this bound was first set on,
        # 1.4e-4 to 3.1e-4 measured on an AVX-512 one (2026-12-19; oneDNN picks other
        # kernels there). The bound is there to catch a wrong layout or weight order, not
        # round-off.
        assert np.abs(got - want).max() <= 1e-3, np.abs(got - want).max()
        if discrete:
            assert np.array_equal(got.argmax(1), want.argmax(1))

    # The car's path: OpenVINO converts the frozen graph; the same actions come out.
    import openvino as ov

    model = ov.convert_model(str(out / "agent" / "model.pb"))
    compiled = ov.Core().compile_model(model, "CPU", {"INFERENCE_PRECISION_HINT": "f32"})
    # OpenVINO's TensorFlow frontend names the inputs as tensors (`<placeholder>:0`).
    got_ov = np.concatenate(
        [compiled({f"{k}:0": v for k, v in feeds(o).items()})[compiled.outputs[0]] for o in obs]
    )
    if discrete:
        assert np.array_equal(got_ov.argmax(1), want.argmax(1))
    else:
        assert np.abs(got_ov - want).max() <= 1e-3
