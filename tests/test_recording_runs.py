"""Recorded runs: `v2x experiment --record` and `launch.sh --record DIR` write one rosbag2
bag per episode, named after method, vehicle count and seed, that holds the episode as the
bridge ran it. The experiment's bag is read with `rosbags`, the launcher's with `mcap` +
`mcap-ros2-support`; both are checked against the bridge's episode summary, and the
launcher's markers and diagnostics against the states and groups of the same bag."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("v2x_msgs.msg")

from bags import check_diagnostics, check_episode, check_markers, read_with_mcap, read_with_rosbags  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def recorded_experiment(tmp_path_factory, bin_dir, ros_env, domain_id):
    out = tmp_path_factory.mktemp("recorded_experiment")
    cmd = [
        str(bin_dir / "v2x"), "experiment", "--methods", "iign", "--vehicles", "3", "--seeds", "1",
        "--jobs", "1", "--domain-base", str(domain_id + 3), "--out", str(out), "--record",
    ]
    done = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-4000:]
    return out


def test_experiment_records_each_episode_into_a_bag_named_after_it(recorded_experiment):
    (episode,) = [json.loads(line) for line in (recorded_experiment / "episodes.jsonl").read_text().splitlines()]
    assert episode["failure"] is None, episode["failure"]
    directory = recorded_experiment / "episodes" / "iign_n3_s1"
    bag = directory / "bag_iign_n3_s1"
    assert sorted(p.name for p in bag.iterdir()) == ["bag_iign_n3_s1_0.mcap", "metadata.yaml"]

    messages, counts = read_with_rosbags(bag)
    summary = json.loads((directory / "episode.json").read_text())
    check_episode(messages, counts, summary)
    assert sorted(summary["cleared"]) == sorted(episode["cleared_vehicles"])

    # The negotiations the experiment counted are the settled records in the bag (a lone
    # vehicle's group settles without a record, with 0 rounds).
    levels = {0: "intra", 1: "inter"}
    settled = sorted((levels[r.level], r.round, r.fallback) for r in messages["/v2x/negotiation/records"]
                     if r.settled)
    counted = sorted((g["level"], g["rounds"], g["fallback"]) for g in episode["rounds"]
                     if not (g["size"] == 1 and g["rounds"] == 0))
    assert settled == counted
    assert settled, "no negotiation in the episode"


@pytest.fixture(scope="module")
def launcher_recording(tmp_path_factory, bin_dir, domain_id):
    """An I&IGN episode of 4 vehicles recorded by `launch.py --record`: its stderr, the bag
    directory, the MCAP file read with `mcap` + `mcap-ros2-support`, and the summary."""
    tmp_path = tmp_path_factory.mktemp("launcher_recording")
    record_dir = tmp_path / "bags"
    out = tmp_path / "episode.json"
    done = subprocess.run(
        [sys.executable, str(ROOT / "launch_scripts" / "launch.py"), "--vehicles", "4", "--seed", "2",
         "--mode", "iign", "--domain-id", str(domain_id), "--bin-dir", str(bin_dir),
         "--log-dir", str(tmp_path / "logs"), "--out", str(out), "--record", str(record_dir),
         "--bridge-args", "--linger 0.2"],
        capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr[-4000:]
    bag = record_dir / "bag_iign_n4_s2"
    messages, counts = read_with_mcap(bag / "bag_iign_n4_s2_0.mcap")
    return done.stderr, bag, messages, counts, json.loads(out.read_text())


def test_launcher_records_the_run_and_stops_the_recorder_last(launcher_recording):
    stderr, bag, messages, counts, summary = launcher_recording
    assert f"recorded {bag}" in stderr
    assert sorted(p.name for p in bag.iterdir()) == ["bag_iign_n4_s2_0.mcap", "metadata.yaml"]
    assert summary["end_reason"] == "all_cleared"
    check_episode(messages, counts, summary)


def test_the_bag_holds_markers_of_every_step_and_every_nodes_diagnostics(launcher_recording):
    _stderr, _bag, messages, _counts, summary = launcher_recording
    check_markers(messages)
    check_diagnostics(messages, vehicles=len(summary["vehicles"]))


def test_launcher_refuses_to_overwrite_a_bag(tmp_path, bin_dir, domain_id):
    (tmp_path / "bag_iign_n2_s0").mkdir()
    done = subprocess.run(
        [sys.executable, str(ROOT / "launch_scripts" / "launch.py"), "--vehicles", "2", "--domain-id",
         str(domain_id), "--bin-dir", str(bin_dir), "--record", str(tmp_path)],
        capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "exists already" in done.stderr
