"""Discovery you can count on: the lock-step bridge (rclpy) starts step 0 only when it
sees every node of the graph by name, subscribed to the states, and discovery has settled;
a graph that stops leaves the ROS graph at once (no stale `_NODE_NAME_UNKNOWN_` endpoints);
and an rclpy node that was up before the graph gets the episode's state steps.

Runs the trial of launch_scripts/discovery_soak.py (which runs it 60 times and also reports
what the early observer had seen at step 0: not yet always everything, see
docs/RESULTS.md "Discovery") on a few start-ups of the whole graph, no restarts.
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
def test_the_bridge_starts_on_the_whole_graph_and_a_stopped_graph_leaves_no_trace(observer, domain_id, bin_dir, tmp_path, run):
    spec = GraphSpec(vehicles=VEHICLES, seed=run, domain_id=domain_id, bin_dir=bin_dir, log_dir=tmp_path / "logs",
                     out=tmp_path / "episode.json", bridge_args=["--max-steps", "10"])
    t = run_trial(observer, spec)
    print(t.line())
    assert not t.problems, t.line()
    d = t.discovery
    assert d["ready"] and d["states_subscriptions"] >= len(expected_nodes(VEHICLES)) - 1
    # The observer got the steps from its match on (all of them in most start-ups).
    assert t.steps_seen and sorted(set(t.steps_seen)) == list(range(min(t.steps_seen), t.steps_published + 1))
