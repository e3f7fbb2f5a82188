"""The hosts harness (launch_scripts/hosts.py): the world, RSU and vehicle hosts are
separate network namespaces on one bridge, and DDS discovery works across them for both
RustDDS (a node on the RSU host) and Fast DDS (an rclpy node on the world host).
Skipped, with the reason, only where network namespaces cannot be created."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "launch_scripts"))
from hosts import Hosts, HostsError, host_of  # noqa: E402

# Run on the world host: waits for the RSU host's group_divider by name and subscription.
WORLD_OBSERVER = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, sys.argv[1])
    from discovery_soak import Observer
    o = Observer(int(sys.argv[2]))
    t0 = time.monotonic()
    while time.monotonic() - t0 < 15:
        v = o.view()
        if ("group_divider", "/") in v.nodes and v.states_subscriptions >= 1:
            print("seen", flush=True)
            break
        time.sleep(0.05)
    o.close()
""")


@pytest.fixture
def hosts():
    h = Hosts(f"t{os.getpid() % 10000}")
    try:
        h.up()
    except HostsError as e:
        pytest.skip(f"network namespaces cannot be created here: {e}")
    yield h
    h.down()
    left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert h.hub not in left and not any(ns in left for ns in h.namespaces.values())


def test_processes_are_placed_on_their_hosts():
    assert host_of("vehicle_agent_cav3") == "veh"
    assert {host_of(n) for n in ("group_divider", "rsu_negotiator", "action_planner")} == {"rsu"}
    assert host_of("bridge") == host_of("recorder") == "world"


def test_dds_discovery_crosses_the_hosts(hosts, bin_dir, ros_env, domain_id):
    observer = subprocess.Popen(
        hosts.wrap("world", [sys.executable, "-c", WORLD_OBSERVER, str(ROOT / "launch_scripts"), str(domain_id)]),
        env=ros_env, stdout=subprocess.PIPE, text=True)
    node = subprocess.Popen(hosts.wrap("rsu", [str(bin_dir / "group_divider")]), env=ros_env,
                            stderr=subprocess.DEVNULL)
    try:
        out, _ = observer.communicate(timeout=40)
    finally:
        node.send_signal(signal.SIGTERM)
        node.wait(timeout=10)
    assert observer.returncode == 0 and "seen" in out, out
    assert node.returncode == 0
