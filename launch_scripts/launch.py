"""Runs one episode of the whole v2x graph: group_divider, one vehicle_agent per vehicle,
rsu_negotiator, action_planner, graph_visualizer and the highway-env bridge (lock-step, or --sync realtime), on one ROS
domain (the processes and their arguments as `v2x graph` composes them, the same
composition `v2x experiment` starts), and stops every process it started when the episode ends, on Ctrl-C / SIGTERM,
or when a node dies (every child also gets SIGTERM if this launcher is killed).
With --record DIR the `recorder` records the run into the rosbag2 bag
DIR/bag_<mode>_n<N>_s<seed>: it starts before the other processes and is stopped after
them, with SIGINT, so that the bag is complete.

Usage (through launch_scripts/launch.sh, which sources env.sh first):
  launch.sh --vehicles 4 --seed 3 --mode iign [--out episode.json] [--domain-id 42]
            [--log-dir DIR] [--dt-safe 1.5] [--reasoner rule]
            [--node-args "--order-timeout 5"] [--bridge-args "--time-limit 60"]
            [--record DIR] [--sync lockstep|realtime] [--realtime-factor 1.0]

Exit status: the bridge's (0 = the episode ended by itself, 1 = aborted), 1 if a node
died first or the recorder failed, 2 for bad arguments, 130 when interrupted.

`Graph` is also used by the tests (tests/test_nodes_e2e.py) to run episodes.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GRACE_S = 3.0  # how long a process may take to exit after SIGTERM
RECORDER_GRACE_S = 20.0  # how long the recorder may take to finish the bag after SIGINT
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the launcher dies, however it dies."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM) != 0:
        raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG)")


@dataclass
class GraphSpec:
    vehicles: int
    seed: int = 0
    mode: str = "iign"
    domain_id: int = 0
    bin_dir: Path = ROOT / "target" / "release"
    log_dir: Path | None = None
    out: Path | None = None
    dt_safe: float | None = None  # to the deciding nodes (nodes' default if None)
    reasoner: str | None = None  # to the negotiating nodes (nodes' default if None)
    node_args: list[str] = field(default_factory=list)  # to every Rust node
    bridge_args: list[str] = field(default_factory=list)
    record_dir: Path | None = None  # record the run into a bag in this directory
    sync: str = "lockstep"  # or "realtime": simulated time at wall rate (x realtime_factor)
    realtime_factor: float = 1.0

    @property
    def bag(self) -> Path | None:
        """The bag directory of the recording: bag_<mode>_n<N>_s<seed> in record_dir."""
        if self.record_dir is None:
            return None
        return self.record_dir / f"bag_{self.mode}_n{self.vehicles}_s{self.seed}"

    def validate(self) -> None:
        if not 0 <= self.domain_id <= 232:
            raise ValueError("--domain-id must be in 0..232")
        binaries = ["v2x", "group_divider", "vehicle_agent", "rsu_negotiator", "action_planner", "graph_visualizer"]
        if self.bag is not None:
            binaries.append("recorder")
            if self.bag.exists():
                raise ValueError(f"the bag {self.bag} exists already; remove it or record elsewhere")
        for name in binaries:
            if not (self.bin_dir / name).is_file():
                raise ValueError(f"no {name} in {self.bin_dir}: run `cargo build --release` first")


    def processes(self) -> list[Process]:
        """The episode's processes, bridge last, as `v2x graph` composes them (the one
        composition of the graph, shared with `v2x experiment`)."""
        cmd = [str(self.bin_dir / "v2x"), "graph", "--vehicles", str(self.vehicles), "--seed", str(self.seed),
               "--mode", self.mode, "--domain-id", str(self.domain_id), "--bin-dir", str(self.bin_dir),
               "--bridge", str(Path(sys.executable).parent / "v2x-bridge")]
        if self.out is not None:
            cmd += ["--out", str(self.out)]
        if self.dt_safe is not None:
            cmd += ["--dt-safe", str(self.dt_safe)]
        if self.reasoner is not None:
            cmd += ["--reasoner", self.reasoner]
        cmd += [f"--node-arg={a}" for a in self.node_args]
        cmd += ["--sync", self.sync, "--realtime-factor", str(self.realtime_factor)]
        cmd += [f"--bridge-arg={a}" for a in self.bridge_args]
        return plan(cmd)


@dataclass
class Process:
    """One process of the graph, as `v2x graph` prints it."""
    name: str
    argv: list[str]
    env: dict[str, str]


def plan(cmd: list[str]) -> list[Process]:
    """Runs `v2x graph ...` (``cmd``) and returns its processes; ``ValueError`` with
    its message if it refuses the arguments."""
    r = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True)
    if r.returncode != 0:
        raise ValueError(r.stderr.strip().removeprefix("v2x: "))
    return [Process(p["name"], [p["program"], *p["args"]], dict(p["env"])) for p in json.loads(r.stdout)]


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log: Path


class Graph:
    """The processes of one episode. Use as a context manager: leaving it stops them all."""

    def __init__(self, spec: GraphSpec):
        spec.validate()
        self.spec = spec
        self.log_dir = spec.log_dir or Path(tempfile.mkdtemp(prefix="v2x-graph-"))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.children: list[Child] = []
        self.bridge: Child | None = None
        self.recorder: Child | None = None
        self.timings: dict[str, float] = {}
        self._t0 = time.monotonic()
        self.processes = spec.processes()

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _env(self) -> dict[str, str]:
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(self.spec.domain_id)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (str(ROOT / "bridge_py"), env.get("PYTHONPATH", "")) if p)
        return env

    def _spawn(self, name: str, cmd: list[str], env: dict[str, str] | None = None) -> Child:
        log = self.log_dir / f"{name}.log"
        with open(log, "wb") as f:
            proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                    env={**self._env(), **(env or {})}, preexec_fn=_die_with_parent)
        child = Child(name, proc, log)
        self.children.append(child)
        return child

    def node_commands(self) -> list[tuple[str, list[str]]]:
        """(name, argv) of every Rust node."""
        return [(p.name, p.argv) for p in self.processes[:-1]]

    def bridge_command(self) -> list[str]:
        return self.processes[-1].argv

    def start_nodes(self) -> None:
        """Starts the Rust nodes."""
        for p in self.processes[:-1]:
            self._spawn(p.name, p.argv, p.env)
        self.timings["nodes_spawned_s"] = time.monotonic() - self._t0

    def start_recorder(self) -> None:
        """Starts the recorder (if recording) into ``spec.bag``."""
        bag = self.spec.bag
        if bag is not None:
            bag.parent.mkdir(parents=True, exist_ok=True)
            self.recorder = self._spawn("recorder", [str(self.spec.bin_dir / "recorder"), "--output", str(bag)])

    def start(self) -> None:
        """Starts the recorder (if recording), the nodes, then the bridge (the lock-step
        bridge holds step 0 until the planner answers; the states are transient local, so
        late nodes still get it)."""
        self.start_recorder()
        self.start_nodes()
        bridge = self.processes[-1]
        self.bridge = self._spawn(bridge.name, bridge.argv, bridge.env)

    def dead_node(self) -> Child | None:
        return next((c for c in self.children if c is not self.bridge and c.proc.poll() is not None), None)

    def wait(self, timeout: float | None = None) -> int:
        """Waits for the bridge to end; returns its exit status (1 if a node died first).

        Raises ``TimeoutError`` after ``timeout`` seconds."""
        assert self.bridge is not None, "start() first"
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            rc = self.bridge.proc.poll()
            if rc is not None:
                self.timings["bridge_done_s"] = time.monotonic() - self._t0
                return rc
            dead = self.dead_node()
            if dead is not None:
                print(f"[launch] {dead.name} exited with {dead.proc.returncode}; see {dead.log}", file=sys.stderr)
                return 1
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"the episode did not end within {timeout} s")
            time.sleep(0.02)

    def stop(self) -> dict[str, int | None]:
        """SIGTERM to every process still running, SIGKILL after the grace period; then
        the recorder (last, so that it has everything) SIGINT, SIGKILL after
        ``RECORDER_GRACE_S``. Returns each one's exit status (negative: killed by that
        signal)."""
        t = time.monotonic()
        _terminate([c for c in self.children if c is not self.recorder], signal.SIGTERM, GRACE_S)
        if self.recorder is not None:
            _terminate([self.recorder], signal.SIGINT, RECORDER_GRACE_S)
        self.timings["stop_s"] = time.monotonic() - t
        return {c.name: c.proc.returncode for c in self.children}


def _terminate(children: list[Child], signum: int, grace_s: float) -> None:
    """Sends ``signum`` to every child still running, SIGKILL to those alive after ``grace_s``."""
    for c in children:
        if c.proc.poll() is None:
            c.proc.send_signal(signum)
    deadline = time.monotonic() + grace_s
    for c in children:
        try:
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"[launch] {c.name} ignored {signal.Signals(signum).name}; killing it", file=sys.stderr)
            c.proc.kill()
            c.proc.wait()


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="launch.sh", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--vehicles", type=int, required=True, help="number of vehicles N")
    p.add_argument("--seed", type=int, default=0, help="episode seed")
    p.add_argument("--mode", default="iign", help="decision mode: ivd, ign, iign, fcfs, optimal (or idm: the bridge alone)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS domain (default: ROS_DOMAIN_ID, else 0)")
    p.add_argument("--out", type=Path, default=None, help="episode summary JSON (the bridge's --out)")
    p.add_argument("--log-dir", type=Path, default=None, help="one log file per process (default: a new temp dir)")
    p.add_argument("--bin-dir", type=Path, default=ROOT / "target" / "release", help="the Rust executables")
    p.add_argument("--dt-safe", type=float, default=None, help="safety time gap [s] (nodes' default 1.5)")
    p.add_argument("--reasoner", default=None, help="the negotiation's reasoner: rule (default), embedded, openai")
    p.add_argument("--node-args", default="", help="more arguments for every Rust node (one string)")
    p.add_argument("--bridge-args", default="", help="more arguments for the bridge (one string)")
    p.add_argument("--sync", choices=("lockstep", "realtime"), default="lockstep",
                   help="lockstep: the simulation waits for every command; realtime: simulated time "
                        "runs at wall rate and a vehicle without a valid command performs its "
                        "minimal-risk manoeuvre")
    p.add_argument("--realtime-factor", type=float, default=1.0, help="realtime: sim seconds per wall second")
    p.add_argument("--timeout", type=float, default=None, help="abort after this many wall seconds")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="record the run into the rosbag2 bag DIR/bag_<mode>_n<N>_s<seed>")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    domain = args.domain_id
    if domain is None:
        domain = int(os.environ.get("ROS_DOMAIN_ID") or 0)
    spec = GraphSpec(vehicles=args.vehicles, seed=args.seed, mode=args.mode, domain_id=domain,
                     bin_dir=args.bin_dir, log_dir=args.log_dir, out=args.out, dt_safe=args.dt_safe,
                     reasoner=args.reasoner, node_args=shlex.split(args.node_args),
                     bridge_args=shlex.split(args.bridge_args), record_dir=args.record,
                     sync=args.sync, realtime_factor=args.realtime_factor)
    try:
        graph = Graph(spec)
    except ValueError as e:
        print(f"launch: error: {e}", file=sys.stderr)
        return 2
    interrupted = []

    def on_signal(signum, _frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    print(f"[launch] {args.vehicles} vehicles, seed {args.seed}, mode {args.mode}, domain {domain}; "
          f"logs in {graph.log_dir}", file=sys.stderr)
    rc = 1
    with graph:
        try:
            graph.start()
            rc = graph.wait(args.timeout)
        except KeyboardInterrupt:
            rc = 130
        except TimeoutError as e:
            print(f"[launch] {e}", file=sys.stderr)
            rc = 1
    if graph.recorder is not None:
        if graph.recorder.proc.returncode == 0:
            print(f"[launch] recorded {spec.bag}", file=sys.stderr)
        else:
            print(f"[launch] the recorder failed ({graph.recorder.proc.returncode}); see {graph.recorder.log}",
                  file=sys.stderr)
            rc = rc or 1
    t = graph.timings
    print(f"[launch] bridge exit {rc}; wall {t.get('bridge_done_s', float('nan')):.2f} s to the end of the "
          f"episode, {t.get('stop_s', float('nan')):.2f} s to stop", file=sys.stderr)
    if args.out is not None and args.out.exists():
        s = json.loads(args.out.read_text())
        print(f"[launch] {s['end_reason']}: {s['steps']} steps, cleared {len(s['cleared'])}, "
              f"crashed {len(s['crashed'])}", file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main())
