"""Discovery you can count on: an rclpy node that is up before the graph sees, by the
time step 0 reaches it, every node's name, every topic and every node's subscription to
the states, and gets every state step; the lock-step bridge starts only once discovery
has settled; a graph that stops leaves the ROS graph at once (no stale endpoints).

Runs the trial of launch_scripts/discovery_soak.py (which runs it 60 times) on a few
start-ups of the whole graph (the four node kinds and the bridge), no restarts.
"""

import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("v2x_msgs.msg")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "launch_scripts"))
from discovery_soak import Observer, expected_nodes, run_trial  # noqa: E402
from launch import GraphSpec  # noqa: E402

STARTUPS = 5
VEHICLES = 2


@pytest.fixture(scope="module")
def observer(domain_id):
    o = Observer(domain_id)
    yield o
    o.close()


@pytest.mark.parametrize("run", range(STARTUPS))
def test_an_observer_up_first_sees_the_whole_graph_before_step_0(observer, domain_id, bin_dir, tmp_path, run):
    spec = GraphSpec(vehicles=VEHICLES, seed=run, domain_id=domain_id, bin_dir=bin_dir, log_dir=tmp_path / "logs",
                     out=tmp_path / "episode.json", bridge_args=["--max-steps", "10"])
    t = run_trial(observer, spec)
    print(t.line())
    assert not t.problems, t.line()
    # The bridge itself saw every node named and subscribed before its step 0.
    assert t.discovery["ready"] and t.discovery["states_subscriptions"] >= len(expected_nodes(VEHICLES)) - 1
    assert len(t.discovery["nodes"]) >= len(expected_nodes(VEHICLES)) - 1
