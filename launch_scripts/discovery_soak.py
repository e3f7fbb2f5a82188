"""Discovery soak: starts the whole graph (group_divider, the vehicle agents, rsu_negotiator,
action_planner and the lock-step bridge) again and again beside an rclpy observer that was
up before it, and counts the start-ups in which anything was missed.

Misses (the exit status): the bridge did not start with every node of the graph named in
its ROS graph and subscribed to the states (its summary's `bridge.discovery`), or, after
the graph stopped, its nodes and endpoints were still in the observer's graph after
`GONE_S` (a participant that shuts down cleanly disposes of them; otherwise they would
stay, as `_NODE_NAME_UNKNOWN_`, until its lease ends).

Counted apart ("observer missed"): when step 0's states reached the observer, it did not
yet see every node's name, every topic with its type and every node's subscription to
the states (what `ros2 node list` / `ros2 topic info` would show), or it did not get
every state step from step 0 on (it subscribes volatile: no transient-local replay).

Run through launch.sh's environment, inside a private network namespace:
  /work/tools/isolated soak bash -c 'source launch_scripts/env.sh && \
      python launch_scripts/discovery_soak.py --runs 60'
Prints one line per start-up and the totals; exit status 1 if any start-up missed something
or the observer missed something.
tests/test_discovery.py runs the same trial a few times.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launch import Graph, GraphSpec  # noqa: E402

GONE_S = 2.0  # [s wall] for a stopped graph to leave the observer's graph
EPISODE_TIMEOUT_S = 60.0
MAX_STEPS = 10

# Topic -> type of everything the graph (and the bridge) publishes or subscribes.
TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/v2x/map": "v2x_msgs/msg/IntersectionMap",
    "/v2x/vehicle_states": "v2x_msgs/msg/VehicleStateArray",
    "/v2x/episode_status": "v2x_msgs/msg/EpisodeStatus",
    "/v2x/groups": "v2x_msgs/msg/GroupAssignment",
    "/v2x/negotiation/viewpoints": "v2x_msgs/msg/PassOrderViewpoint",
    "/v2x/negotiation/local_orders": "v2x_msgs/msg/PassOrder",
    "/v2x/negotiation/records": "v2x_msgs/msg/NegotiationRecord",
    "/v2x/pass_order": "v2x_msgs/msg/PassOrder",
    "/v2x/acceleration_commands": "v2x_msgs/msg/AccelerationCommandArray",
}
UNKNOWN = "_NODE_NAME_UNKNOWN_"


def expected_nodes(vehicles: int) -> set[tuple[str, str]]:
    """(name, namespace) of every node of a graph of ``vehicles`` vehicles, bridge included."""
    nodes = {("group_divider", "/"), ("rsu_negotiator", "/"), ("action_planner", "/"), ("sim_bridge", "/")}
    return nodes | {("vehicle_agent", f"/cav{i}") for i in range(vehicles)}


@dataclass
class GraphView:
    """What the observer saw of the graph at one moment."""

    nodes: set[tuple[str, str]]
    topics: dict[str, list[str]]
    publisher_nodes: set[str]  # node names of the publishers of TOPICS
    states_subscriptions: int  # others' subscriptions to the states

    def problems(self, want_nodes: set[tuple[str, str]]) -> list[str]:
        out = []
        missing = want_nodes - self.nodes
        if missing:
            out.append(f"nodes not seen: {sorted(missing)}")
        bad = {t: want for t, want in TOPICS.items() if want not in self.topics.get(t, [])}
        if bad:
            out.append(f"topics not seen: {sorted(bad)}")
        if UNKNOWN in self.publisher_nodes:
            out.append(f"a publisher named {UNKNOWN}")
        # Every node but the bridge subscribes to the states.
        if self.states_subscriptions < len(want_nodes) - 1:
            out.append(f"{self.states_subscriptions} of {len(want_nodes) - 1} subscriptions to the states")
        return out


class Observer:
    """An rclpy node on the graph's domain, up before the graph, that records the state
    steps it gets (volatile: only those published after it matched) and its view of the
    graph when step 0 arrives."""

    def __init__(self, domain_id: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from v2x_msgs.msg import VehicleStateArray

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("discovery_observer", context=self.context)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self.lock = threading.Lock()
        self.steps: list[int] = []
        self.at_step0: GraphView | None = None
        self.want: set[tuple[str, str]] = set()
        self.t_step0: float | None = None  # [s monotonic] step 0 arrived
        self.t_complete: float | None = None  # [s monotonic] first state step with nothing missing
        self.node.create_subscription(VehicleStateArray, "/v2x/vehicle_states", self._on_states, qos)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while self.running:
            self.executor.spin_once(timeout_sec=0.02)

    def _on_states(self, msg) -> None:
        now = time.monotonic()
        view = self.view() if msg.step == 0 or self.t_complete is None else None
        with self.lock:
            self.steps.append(msg.step)
            if msg.step == 0 and self.at_step0 is None:
                self.at_step0, self.t_step0 = view, now
            if view is not None and self.t_complete is None and not view.problems(self.want):
                self.t_complete = now

    def reset(self, want: set[tuple[str, str]]) -> None:
        with self.lock:
            self.steps, self.at_step0, self.want = [], None, want
            self.t_step0 = self.t_complete = None

    def lag_s(self) -> float | None:
        """Seconds from step 0 to the first state step at which the observer saw the whole
        graph (0 if it did at step 0); None if it never did during the episode."""
        with self.lock:
            if self.t_step0 is None or self.t_complete is None:
                return None
            return max(0.0, self.t_complete - self.t_step0)

    def view(self) -> GraphView:
        n = self.node
        me = (n.get_name(), n.get_namespace())
        pubs = {i.node_name for t in TOPICS for i in n.get_publishers_info_by_topic(t)}
        subs = [i for i in n.get_subscriptions_info_by_topic("/v2x/vehicle_states") if i.node_name != me[0]]
        return GraphView(nodes=set(n.get_node_names_and_namespaces()) - {me},
                         topics=dict(n.get_topic_names_and_types()), publisher_nodes=pubs,
                         states_subscriptions=len(subs))

    def leftovers(self, nodes: set[tuple[str, str]]) -> list[str]:
        """What is left in the graph of ``nodes`` and of the endpoints of TOPICS but the
        observer's own subscription."""
        v = self.view()
        out = [f"node {ns.rstrip('/')}/{name}" for name, ns in sorted(v.nodes & nodes)]
        out += [f"publisher of {t} ({i.node_name})" for t in TOPICS for i in self.node.get_publishers_info_by_topic(t)]
        if v.states_subscriptions:
            out.append(f"{v.states_subscriptions} subscriptions to the states")
        return out

    def wait_gone(self, nodes: set[tuple[str, str]], timeout: float) -> tuple[float | None, list[str]]:
        """Seconds until nothing of ``nodes`` is left (``leftovers``), or None and what is
        left after ``timeout``."""
        t0 = time.monotonic()
        while True:
            left = self.leftovers(nodes)
            if not left:
                return time.monotonic() - t0, []
            if time.monotonic() - t0 > timeout:
                return None, left
            time.sleep(0.02)

    def close(self) -> None:
        self.running = False
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


@dataclass
class Trial:
    """The outcome of one start-up."""

    rc: int
    steps_published: int  # the bridge's summary
    steps_seen: list[int]
    at_step0: GraphView | None
    discovery: dict  # the bridge's summary["bridge"]["discovery"]
    gone_s: float | None
    lag_s: float | None  # step 0 -> the observer saw the whole graph (Observer.lag_s)
    wall_s: float
    problems: list[str] = field(default_factory=list)  # the bridge's start, the stop
    observer_misses: list[str] = field(default_factory=list)  # the observer's view at step 0

    def missed(self) -> bool:
        return bool(self.problems or self.observer_misses)

    def line(self) -> str:
        gone = "stale" if self.gone_s is None else f"{self.gone_s:.2f}"
        lag = "never" if self.lag_s is None else f"{self.lag_s:.2f}"
        head = (f"rc {self.rc}, bridge waited {self.discovery.get('wait_s', float('nan')):.2f} s, "
                f"steps {len(set(self.steps_seen))}/{self.steps_published + 1}, whole graph {lag} s after step 0, "
                f"gone after {gone} s, "
                f"{self.wall_s:.1f} s")
        out = head
        if self.problems:
            out += " | MISS: " + "; ".join(self.problems)
        if self.observer_misses:
            out += " | OBSERVER MISSED: " + "; ".join(self.observer_misses)
        return out


def run_trial(observer: Observer, spec: GraphSpec, timeout: float = EPISODE_TIMEOUT_S) -> Trial:
    """Starts the graph of ``spec`` (its ``out`` must be set) beside ``observer``, runs the
    episode, stops the graph, and checks what the observer and the bridge saw."""
    assert spec.out is not None
    want = expected_nodes(spec.vehicles)
    observer.reset(want)
    t0 = time.monotonic()
    with Graph(spec) as graph:
        graph.start()
        try:
            rc = graph.wait(timeout)
        except TimeoutError:
            rc = -1
    gone, left = observer.wait_gone(want, GONE_S)
    wall = time.monotonic() - t0
    summary = json.loads(spec.out.read_text()) if spec.out.exists() else {}
    with observer.lock:
        steps, at0 = list(observer.steps), observer.at_step0
    published = summary.get("steps", -1)
    t = Trial(rc=rc, steps_published=published, steps_seen=steps, at_step0=at0,
              discovery=summary.get("bridge", {}).get("discovery", {}), gone_s=gone,
              lag_s=observer.lag_s(), wall_s=wall)
    if rc != 0:
        t.problems.append(f"bridge exit {rc} ({summary.get('end_reason')}; logs {graph.log_dir})")
    seen = {tuple(reversed(n.rsplit("/", 1))) if "/" in n else (n, "") for n in t.discovery.get("nodes", [])}
    unseen = {(name, ns.strip("/")) for name, ns in want if name != "sim_bridge"} - seen
    if unseen:
        t.problems.append(f"the bridge started without {sorted(unseen)}")
    if t.discovery.get("states_subscriptions", 0) < len(want) - 1:
        t.problems.append(f"the bridge started with {t.discovery.get('states_subscriptions')} subscriptions")
    if at0 is None:
        t.observer_misses.append("step 0 not received")
    else:
        t.observer_misses += at0.problems(want)
    if sorted(set(steps)) != list(range(published + 1)):
        t.observer_misses.append(f"steps received {sorted(set(steps))[:3]}... of 0..{published}")
    if gone is None:
        t.problems.append(f"after {GONE_S} s the observer still sees {', '.join(left[:4])}"
                          f"{' ...' if len(left) > 4 else ''} ({len(left)})")
    return t


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=60, help="start-ups")
    p.add_argument("--vehicles", type=int, default=2)
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID") or 0))
    p.add_argument("--max-steps", type=int, default=MAX_STEPS, help="steps per episode")
    p.add_argument("--bin-dir", type=Path, default=GraphSpec.bin_dir, help="the Rust executables")
    p.add_argument("--out", type=Path, default=None, help="write every trial as JSON lines here")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="v2x-discovery-soak-"))
    observer = Observer(args.domain_id)
    misses = observer_misses = 0
    out = open(args.out, "w") if args.out else None
    try:
        time.sleep(1.0)  # the observer is up before the first graph
        for i in range(args.runs):
            spec = GraphSpec(vehicles=args.vehicles, seed=i, domain_id=args.domain_id, bin_dir=args.bin_dir,
                             log_dir=work / f"run{i}",
                             out=work / f"run{i}.json", bridge_args=["--max-steps", str(args.max_steps)])
            t = run_trial(observer, spec)
            misses += bool(t.problems)
            observer_misses += bool(t.observer_misses)
            print(f"[soak] {i + 1}/{args.runs}: {t.line()}", flush=True)
            if out:
                out.write(json.dumps({"run": i, "rc": t.rc, "problems": t.problems,
                                      "observer_misses": t.observer_misses, "gone_s": t.gone_s,
                                      "lag_s": t.lag_s, "bridge_discovery": t.discovery,
                                      "wall_s": t.wall_s}) + "\n")
                out.flush()
    finally:
        observer.close()
        if out:
            out.close()
    print(f"[soak] {args.runs} start-ups of {args.vehicles} vehicles: {misses} missed by the bridge or left "
          f"stale; {observer_misses} in which the observer had not seen the whole graph at step 0 "
          f"(logs in {work})")
    return 1 if misses or observer_misses else 0


if __name__ == "__main__":
    sys.exit(main())
