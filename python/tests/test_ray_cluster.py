"""Past one machine (issue 25, item 7): a two-node Ray cluster on loopback.

`ray start --head` and a second `ray start --address=127.0.0.1:PORT`, each with its own temp
dir, one CPU and its own agent ports, so Ray sees two nodes as it would two machines; both
run the venv's Python, which imports racer from the installed wheels. Population based
training (examples/python/pbt_tune.py, population 4) must place trials on both nodes and
exploit a checkpoint that the other node wrote (through the shared storage_path), and RLlib
must run one env runner on each node. The cluster is stopped at the end whatever happens.
"""

import os
import pathlib
import shutil
import socket
import subprocess
import sys
import tempfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
from helpers import TINY
from helpers import load_example as load


def free_ports(n):
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


@pytest.fixture
def cluster():
    """Two Ray nodes on this machine; yields (address, [node ids]) and stops them after."""
    ray_cli = str(pathlib.Path(sys.executable).with_name("ray"))
    # Short: Ray's unix socket paths live under it (at most 107 bytes).
    temp = tempfile.mkdtemp(prefix="rc", dir="/tmp")
    # Ray 2.61 starts nodes with token authentication, and `ray start` refuses to make a token
    # (every node must share one): make the cluster's token first, as a user does on the head
    # before copying ~/.ray/auth_token to each machine. Both nodes here read it from the same
    # home, and so does the driver (ray.init below, and every later test in this process,
    # whose token loader keeps what it read first). Without this the test passed only where
    # an earlier bare ray.init() had left ~/.ray/auth_token.
    made = subprocess.run([ray_cli, "get-auth-token", "--generate"], capture_output=True, text=True, timeout=120)
    assert made.returncode == 0, f"ray get-auth-token --generate\n{made.stdout[-2000:]}\n{made.stderr[-2000:]}"
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    port, *p = free_ports(9)
    common = ["--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--disable-usage-stats"]
    head = [ray_cli, "start", "--head", "--port", str(port), "--include-dashboard", "false", "--temp-dir", f"{temp}/head",
            "--dashboard-agent-listen-port", str(p[0]), "--dashboard-agent-grpc-port", str(p[1]),
            "--metrics-export-port", str(p[2]), "--runtime-env-agent-port", str(p[3]), *common]
    worker = [ray_cli, "start", "--address", f"127.0.0.1:{port}", "--temp-dir", f"{temp}/worker",
              "--dashboard-agent-listen-port", str(p[4]), "--dashboard-agent-grpc-port", str(p[5]),
              "--metrics-export-port", str(p[6]), "--runtime-env-agent-port", str(p[7]), *common]
    try:
        for cmd in (head, worker):
            out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
            assert out.returncode == 0, f"{' '.join(cmd)}\n{out.stdout[-2000:]}\n{out.stderr[-3000:]}"
        import ray

        ray.init(address=f"127.0.0.1:{port}", log_to_driver=False)
        nodes = [n["NodeID"] for n in ray.nodes() if n["Alive"]]
        assert len(nodes) == 2, ray.nodes()
        yield f"127.0.0.1:{port}", nodes
    finally:
        try:
            import ray

            ray.shutdown()
        finally:
            subprocess.run([ray_cli, "stop", "--force"], capture_output=True, env=env, timeout=120)
            shutil.rmtree(temp, ignore_errors=True)


def test_a_two_node_cluster_trains_across_nodes(cluster, tmp_path):
    import ray

    address, nodes = cluster
    pbt = load("pbt_tune")
    storage = tmp_path / "storage"  # the path every node reaches (here: one disk)
    # Synchronous PBT with half the population exploiting at each of 5 points: 10 exploits,
    # each copying a checkpoint from a trial that last ran on either node.
    results = pbt.run(population=4, iterations=12, interval=2, storage=str(storage), base=TINY, synch=True, quantile_fraction=0.5, reuse_actors=False)
    assert not results.errors, results.errors
    rows = []
    for r in results:
        df = r.metrics_dataframe
        assert df["training_iteration"].max() == 12
        rows += df[["trial_id", "node_id", "loaded_from", "racer_module"]].to_dict("records")
    ran_on = {row["node_id"] for row in rows}
    assert ran_on == set(nodes), f"trials ran on {ran_on}, the cluster has {nodes}"
    for row in rows:
        assert "site-packages" in row["racer_module"] and str(ROOT / "python") not in row["racer_module"], row
    loads = [(row["trial_id"], row["node_id"], *row["loaded_from"].split("@")) for row in rows if row["loaded_from"]]
    exploits = [x for x in loads if x[2] != x[0]]
    assert exploits, f"no exploit loaded another trial's checkpoint: {loads}"
    across = [x for x in exploits if x[3] != x[1]]
    assert across, f"every exploit loaded a checkpoint written on its own node: {exploits}"
    assert list(storage.rglob("written_by.json")), "no checkpoint reached the shared storage"

    rl = load("rllib_ppo")
    algo = rl.build(env_runners=2, train_batch=400)
    try:
        runner_nodes = algo.env_runner_group.foreach_env_runner(
            lambda runner: ray.get_runtime_context().get_node_id(), local_env_runner=False
        )
        assert sorted(runner_nodes) == sorted(nodes), f"env runners on {runner_nodes}, nodes {nodes}"
        r = algo.train()
        assert r["env_runners"]["num_env_steps_sampled"] >= 400
    finally:
        algo.stop()
