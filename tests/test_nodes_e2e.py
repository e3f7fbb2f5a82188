"""End to end: the whole graph (every Rust node + the highway-env bridge, lock-step),
started and stopped by the launcher (launch_scripts/launch.py) on this run's private
domain, for I&IGN episodes; the episode summaries are the bridge's --out JSON."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("v2x_msgs.msg")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "launch_scripts"))
from launch import Graph, GraphSpec  # noqa: E402

EPISODE_TIMEOUT_S = 120


def episode(tmp_path, domain_id, bin_dir, vehicles, seed, mode="iign", name="ep", attempt=1):
    """One episode; run once more if its start-up discovery failed (the bridge then ends
    with ``no_planner`` before step 0: a RustDDS participant that never finds the others,
    ros2-client issue #39). Anything else fails the test."""
    out = tmp_path / f"{name}.json"
    spec = GraphSpec(vehicles=vehicles, seed=seed, mode=mode, domain_id=domain_id, bin_dir=bin_dir,
                     log_dir=tmp_path / f"{name}_logs", out=out, bridge_args=["--linger", "0.2"])
    with Graph(spec) as g:
        g.start()
        rc = g.wait(EPISODE_TIMEOUT_S)
        dead = g.dead_node()
    codes = g.stop()
    if attempt == 1 and out.exists() and json.loads(out.read_text())["end_reason"] == "no_planner":
        print(f"{name}: start-up discovery failed ({(g.log_dir / 'bridge.log').read_text()[-300:]}); once more")
        return episode(tmp_path, domain_id, bin_dir, vehicles, seed, mode, f"{name}_again", attempt=2)
    assert dead is None, f"{dead.name} died: {dead.log.read_text()[-2000:]}"
    assert rc == 0, (rc, (g.log_dir / "bridge.log").read_text()[-2000:])
    assert all(c == 0 for c in codes.values()), codes
    return json.loads(out.read_text()), g


@pytest.mark.parametrize("vehicles,seed", [(2, 1), (4, 2)])
def test_iign_episode_clears_every_vehicle_without_a_crash(tmp_path, domain_id, bin_dir, vehicles, seed):
    s, g = episode(tmp_path, domain_id, bin_dir, vehicles, seed)
    assert s["end_reason"] == "all_cleared", s["end_reason"]
    assert sorted(s["cleared"]) == [f"cav{i}" for i in range(vehicles)]
    assert s["crashed"] == [] and s["crashes"] == []
    b = s["bridge"]
    assert b["timeouts"] == 0 and b["defaulted_commands"] == 0, b
    assert b["ignored_commands"] == {}, b
    # The nodes warned about nothing (their own lines read "LEVEL [/node] ...").
    for log in g.log_dir.glob("*.log"):
        if log.name != "bridge.log":
            warnings = [line for line in log.read_text().splitlines() if line.startswith("WARN [/")]
            assert warnings == [], (log, warnings)


def test_the_same_episode_twice_gives_the_same_trajectories(tmp_path, domain_id, bin_dir):
    a, _ = episode(tmp_path, domain_id, bin_dir, 4, 5, name="first")
    b, _ = episode(tmp_path, domain_id, bin_dir, 4, 5, name="second")
    traj = lambda s: {v["id"]: v["trajectory"] for v in s["vehicles"]}
    assert traj(a) == traj(b)
    assert a["steps"] == b["steps"] and a["cleared"] == b["cleared"]


def test_the_launcher_stops_everything_on_sigint(tmp_path, domain_id, bin_dir):
    log_dir = tmp_path / "logs"
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "launch_scripts" / "launch.py"), "--vehicles", "3", "--seed", "0",
         "--domain-id", str(domain_id), "--bin-dir", str(bin_dir), "--log-dir", str(log_dir),
         "--bridge-args", "--time-limit 600 --realtime-factor 1 --sync realtime"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # The processes launch.py starts: what `v2x graph` composes for the same graph.
    plan = subprocess.run([str(bin_dir / "v2x"), "graph", "--vehicles", "3", "--seed", "0"],
                          capture_output=True, text=True, check=True)
    expected = len(json.loads(plan.stdout))
    # Wait until every child runs (one log file each), then interrupt.
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and len(list(log_dir.glob("*.log"))) < expected:
        time.sleep(0.1)
    time.sleep(2.0)
    children = [int(p) for p in subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                                               text=True).stdout.split()]
    assert len(children) == expected, (children, expected)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    for pid in children:
        assert not os.path.exists(f"/proc/{pid}") or _is_zombie(pid), f"process {pid} outlived the launcher"


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1].startswith("Z")
    except FileNotFoundError:
        return True
