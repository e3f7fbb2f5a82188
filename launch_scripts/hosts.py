"""Hosts for the v2x graph: Linux network namespaces joined by veth links to one bridge,
so that the world (the highway-env bridge), the RSU side (group_divider, rsu_negotiator,
action_planner) and the vehicle agents talk over a network, not one host's interfaces.

Layout (`Hosts("t1")`, created and removed here; root is needed):

    v2x-t1-hub:    br0 (a Linux bridge, IGMP snooping off so multicast floods)
    v2x-t1-world:  eth0 10.231.0.11/24 --veth-- br0   (bridge, recorder, observers)
    v2x-t1-rsu:    eth0 10.231.0.12/24 --veth-- br0   (group_divider, rsu_negotiator, action_planner)
    v2x-t1-veh:    eth0 10.231.0.13/24 --veth-- br0   (vehicle_agent x N)

Every host has `lo` up and a multicast route on `eth0`: RustDDS needs a multicast-capable
non-loopback interface, and both RustDDS and Fast DDS discover over the SPDP multicast
group, so DDS discovery works across the hosts with no configuration. Addresses exist only
inside these namespaces. `HostGraph` is `launch.Graph` with every process started on its
host (`ip netns exec`).

Usage: `python launch_scripts/hosts.py up NAME` / `down NAME` (for manual runs), or
`with Hosts(name) as hosts: HostGraph(spec, hosts)...`.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launch import Child, Graph, GraphSpec  # noqa: E402

HOSTS = ("world", "rsu", "veh")
SUBNET = "10.231.0"


class HostsError(RuntimeError):
    """A namespace, link or address could not be made (not root, no netns support)."""


def _ip(*args: str) -> None:
    r = subprocess.run(["ip", *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise HostsError(f"ip {' '.join(args)}: {r.stderr.strip()}")


def host_of(process: str) -> str:
    """The host of a graph process, by its name in `v2x graph`'s plan."""
    if process.startswith("vehicle_agent"):
        return "veh"
    if process in ("group_divider", "rsu_negotiator", "action_planner"):
        return "rsu"
    return "world"  # the bridge, the recorder, anything else


class Hosts:
    """The namespaces of one run; a context manager (leaving it removes them)."""

    def __init__(self, name: str):
        if not name.replace("-", "").isalnum() or len(name) > 8:
            raise HostsError(f"host set name {name!r}: up to 8 letters, digits or '-'")
        self.name = name
        self.hub = f"v2x-{name}-hub"
        self.namespaces = {h: f"v2x-{name}-{h}" for h in HOSTS}

    def address(self, host: str) -> str:
        return f"{SUBNET}.{11 + HOSTS.index(host)}"

    def up(self) -> Hosts:
        self.down()  # leftovers of an interrupted run
        try:
            _ip("netns", "add", self.hub)
            _ip("-n", self.hub, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
            _ip("-n", self.hub, "link", "set", "br0", "up")
            for i, (host, ns) in enumerate(self.namespaces.items()):
                _ip("netns", "add", ns)
                _ip("-n", ns, "link", "set", "lo", "up")
                # The veth pair is made in the host and its far end moved to the hub.
                _ip("-n", ns, "link", "add", "eth0", "type", "veth", "peer", "name", f"p{i}")
                _ip("-n", ns, "link", "set", f"p{i}", "netns", self.hub)
                _ip("-n", self.hub, "link", "set", f"p{i}", "master", "br0")
                _ip("-n", self.hub, "link", "set", f"p{i}", "up")
                _ip("-n", ns, "addr", "add", f"{self.address(host)}/24", "dev", "eth0")
                _ip("-n", ns, "link", "set", "eth0", "multicast", "on")
                _ip("-n", ns, "link", "set", "eth0", "up")
                _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", "eth0")
        except HostsError:
            self.down()
            raise
        return self

    def down(self) -> None:
        """Removes the namespaces (their veth links go with them); quiet if absent."""
        for ns in (*self.namespaces.values(), self.hub):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)

    def wrap(self, host: str, argv: list[str]) -> list[str]:
        """``argv`` run on ``host``."""
        return ["ip", "netns", "exec", self.namespaces[host], *argv]

    def __enter__(self) -> Hosts:
        return self.up()

    def __exit__(self, *exc) -> None:
        self.down()


class HostGraph(Graph):
    """`Graph` with each process on its host (`host_of`)."""

    def __init__(self, spec: GraphSpec, hosts: Hosts):
        super().__init__(spec)
        self.hosts = hosts

    def _spawn(self, name: str, cmd: list[str], env: dict[str, str] | None = None) -> Child:
        return super()._spawn(name, self.hosts.wrap(host_of(name), cmd), env)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("action", choices=("up", "down"))
    p.add_argument("name", help="host set name (up to 8 characters)")
    args = p.parse_args(argv)
    hosts = Hosts(args.name)
    try:
        if args.action == "up":
            hosts.up()
            for h, ns in hosts.namespaces.items():
                print(f"{h}: {ns} {hosts.address(h)}")
        else:
            hosts.down()
    except HostsError as e:
        print(f"hosts: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
