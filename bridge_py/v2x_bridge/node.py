"""The rclpy node that runs the intersection simulation for the v2x graph.

Per step it publishes ``/clock``, the vehicle states and the episode status; the map is
published once (transient local). In ``cav`` mode it applies the action planner's
acceleration commands.

Lock-step (default): after publishing the states of step k the bridge waits until every
driving vehicle has a command answering step k, then advances. If they do not all arrive
within ``--step-timeout`` wall seconds, the missing vehicles perform their minimal-risk
manoeuvre (``--on-missing mrm``; ``hold`` and ``brake`` are unsafe baselines), the step
is counted as a timeout, and after ``--max-timeouts`` consecutive timeouts the episode
is aborted (``planner_timeout``). Real-time (``--sync realtime``): the simulation
advances every ``dt / realtime_factor`` wall seconds with each vehicle's newest valid
command; a vehicle without one performs its minimal-risk manoeuvre (``commands.py``,
``failsafe.py``). A command that arrives within the period is applied over the whole
step it answers (actuation latency below one period is not simulated).

The bridge keeps wall time, not ``/clock``, for itself; every stamp it writes is
simulation time (seconds since the episode start).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass
from typing import Literal

from . import topics
from . import failsafe
from .commands import CommandBuffer
from .health import Counters, Health, diagnostics_msg
from .sim import CavIntersectionEnv, SimConfig, SimError
from .timeline import Timeline

log = logging.getLogger("v2x_bridge")

EXIT_OK = 0
EXIT_ABORTED = 1
EXIT_USAGE = 2


@dataclass(frozen=True)
class BridgeOptions:
    sync: Literal["lockstep", "realtime"] = "lockstep"
    step_timeout: float = 15.0  # [s wall] wait for one step's commands
    max_timeouts: int = 20  # consecutive timed-out steps before aborting
    on_missing: Literal["mrm", "hold", "brake"] = "mrm"
    brake: float = -3.0  # [m/s^2] default command
    realtime_factor: float = 1.0
    max_steps: int | None = None
    wait_for_planner: float = 15.0  # [s wall] discovery of the planner before step 0
    expect_subscribers: int = 1  # states subscriptions (nodes) to wait for before step 0
    settle: float = 0.5  # [s wall] discovery unchanged this long before step 0
    linger: float = 0.5  # [s wall] keep serving after the end so late messages arrive
    gif: str | None = None

    def validate(self) -> None:
        if self.sync not in ("lockstep", "realtime"):
            raise SimError(f"sync must be lockstep or realtime, got {self.sync!r}")
        for name in ("step_timeout", "realtime_factor"):
            if not getattr(self, name) > 0:
                raise SimError(f"{name} must be > 0")
        if self.max_timeouts < 1:
            raise SimError("max_timeouts must be >= 1")
        if self.max_steps is not None and self.max_steps < 0:
            raise SimError("max_steps must be >= 0")
        if self.wait_for_planner < 0 or self.linger < 0 or self.settle < 0:
            raise SimError("wait_for_planner, settle and linger must be >= 0")
        if self.expect_subscribers < 1:
            raise SimError("expect_subscribers must be >= 1")
        if self.gif is not None:
            from .render import VideoError, check_output

            try:
                check_output(self.gif)
            except VideoError as e:
                raise SimError(f"--gif: {e}") from e


def _stats(xs: list[float]) -> dict:
    if not xs:
        return {"n": 0}
    s = sorted(xs)
    pick = lambda q: s[min(len(s) - 1, int(q * len(s)))]
    return {"n": len(s), "mean": sum(s) / len(s), "p50": pick(0.5), "p95": pick(0.95),
            "p99": pick(0.99), "max": s[-1]}


class Bridge:
    """Owns the rclpy node, the simulation and the command buffer of one episode."""

    def __init__(self, sim_cfg: SimConfig, opts: BridgeOptions, domain_id: int | None = None):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from diagnostic_msgs.msg import DiagnosticArray
        from rosgraph_msgs.msg import Clock
        from v2x_msgs.msg import AccelerationCommandArray, EpisodeStatus, IntersectionMap, VehicleStateArray

        from . import convert

        sim_cfg.validate()
        opts.validate()
        self.cfg, self.opts, self.convert = sim_cfg, opts, convert
        self.env = CavIntersectionEnv(sim_cfg)
        # --gif: what the graph exchanges, drawn after the episode (render.py).
        self.timeline = Timeline() if opts.gif else None
        self.render_info: dict = {}
        self.buffer = CommandBuffer(lockstep=opts.sync == "lockstep", on_missing=opts.on_missing,
                                    brake=opts.brake)
        self.stop_reason: str | None = None
        self.timeouts = 0
        self.consecutive_timeouts = 0
        self.step_wall: list[float] = []
        self.mrm_phases: Counter = Counter()
        self.wait_wall: list[float] = []
        self.messages_in = 0
        self.states_wall: dict[int, float] = {}  # step -> wall time its states went out
        self.latency_wall: list[float] = []  # states out -> first command array in [s wall]
        self.discovery: dict = {}  # what the bridge saw of the graph before step 0
        self.health = Health(cav=sim_cfg.mode != "idm")

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(topics.NODE_NAME, context=self.context)
        for name, value in (("vehicles", sim_cfg.n_vehicles), ("seed", sim_cfg.seed),
                            ("mode", sim_cfg.mode), ("sync", opts.sync),
                            ("step_timeout", opts.step_timeout), ("dt", sim_cfg.dt)):
            self.node.declare_parameter(name, value)
        self.logger = self.node.get_logger()
        q = topics.qos
        self.pub_clock = self.node.create_publisher(Clock, topics.CLOCK, q(topics.CLOCK))
        self.pub_map = self.node.create_publisher(IntersectionMap, topics.MAP, q(topics.MAP))
        self.pub_states = self.node.create_publisher(VehicleStateArray, topics.VEHICLE_STATES,
                                                     q(topics.VEHICLE_STATES))
        self.pub_status = self.node.create_publisher(EpisodeStatus, topics.EPISODE_STATUS,
                                                     q(topics.EPISODE_STATUS))
        self.sub_cmd = self.node.create_subscription(
            AccelerationCommandArray, topics.ACCELERATION_COMMANDS, self._on_commands,
            q(topics.ACCELERATION_COMMANDS))
        self.pub_diagnostics = self.node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                                          q(topics.DIAGNOSTICS))
        # Wall time, as the Rust nodes; it fires while the bridge spins (every wait).
        self.node.create_timer(1.0, self._publish_diagnostics)
        if self.timeline is not None:
            self._subscribe_for_video()
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _subscribe_for_video(self) -> None:
        """The division, orders and records, for the video only. Deep histories: a burst
        that arrives between two spins must not push out what a frame needs."""
        from v2x_msgs.msg import GroupAssignment, NegotiationRecord, PassOrder

        tl = self.timeline
        for cls, topic, take in ((GroupAssignment, topics.GROUPS, tl.add_groups),
                                 (PassOrder, topics.PASS_ORDER, tl.add_pass_order),
                                 (PassOrder, topics.LOCAL_ORDERS, tl.add_local_order),
                                 (NegotiationRecord, topics.NEGOTIATION_RECORDS, tl.add_record)):
            self.node.create_subscription(cls, topic, take, topics.qos(topic, depth=1000))

    # --- callbacks ---------------------------------------------------------------------
    def _on_commands(self, msg) -> None:
        self.messages_in += 1
        self.health.commands_arrived(time.monotonic())
        if self.timeline is not None:
            self.timeline.add_commands(msg)
        if self.cfg.mode == "idm":
            self.buffer.ignored["idm_mode"] += len(msg.commands)
            return
        self._note_latency(msg.step)
        step, stamp, valid_until, cmds = self.convert.commands_of(msg)
        for problem in self.buffer.offer(step, stamp, valid_until, cmds, self.env.driving_ids()):
            self.logger.warning(f"ignored: {problem}")

    def _publish_diagnostics(self) -> None:
        b = self.buffer
        counters = Counters(
            deadline_misses=self.timeouts if self.opts.sync == "lockstep" else b.missed_steps,
            rejected=sum(n for reason, n in b.ignored.items() if reason != "idm_mode"),
            mrm_vehicle_steps=b.mrm_steps, command_messages=self.messages_in)
        statuses = self.health.report(time.monotonic(), counters)
        name = self.node.get_fully_qualified_name()
        self.pub_diagnostics.publish(diagnostics_msg(self.convert.stamp(self.env.time), name, statuses))

    def _note_latency(self, step: int) -> None:
        """Wall time from publishing a step's states to the first commands answering it."""
        sent = self.states_wall.pop(step, None)
        if sent is not None:
            self.latency_wall.append(time.monotonic() - sent)

    def request_stop(self, reason: str) -> None:
        self.stop_reason = reason

    # --- running -----------------------------------------------------------------------
    def _spin_until(self, deadline: float, done=lambda: False) -> None:
        while not done() and self.stop_reason is None:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def _other_nodes(self) -> list[tuple[str, str]]:
        me = (self.node.get_name(), self.node.get_namespace())
        return sorted(n for n in self.node.get_node_names_and_namespaces() if n != me)

    def _graph_view(self) -> tuple:
        """What the bridge sees of the graph: its endpoints' matches and the node names."""
        return (self.pub_states.get_subscription_count(), self.pub_map.get_subscription_count(),
                self.pub_clock.get_subscription_count(), self.pub_status.get_subscription_count(),
                self.sub_cmd.get_publisher_count(), tuple(self._other_nodes()))

    def _wait_for_graph(self) -> bool:
        """Waits until discovery has settled before step 0: in cav mode every node of the
        graph (``expect_subscribers``) subscribed to the states and named in the ROS graph
        (its ``ros_discovery_info`` arrived) and the planner's commands matched; then, in
        both modes, the bridge's view of the graph unchanged for ``settle`` seconds. A
        participant that was up first (an rclpy monitor, a recorder) learns of the bridge at
        once but the bridge of it only at its next announcement (250 ms with
        fastdds_profile.xml); the settle time lets its match land, so that it sees step 0."""
        t0 = time.monotonic()
        deadline = t0 + self.opts.wait_for_planner
        n = self.opts.expect_subscribers
        if self.cfg.mode == "idm":
            ready = lambda: True
        else:
            ready = lambda: (self.pub_states.get_subscription_count() >= n
                             and self.sub_cmd.get_publisher_count() > 0
                             and len(self._other_nodes()) >= n)
        self._spin_until(deadline, ready)
        ok = ready()
        if ok:
            view, since = self._graph_view(), time.monotonic()
            while self.stop_reason is None and time.monotonic() - since < self.opts.settle:
                self._spin_until(min(since + self.opts.settle, time.monotonic() + 0.05))
                now = self._graph_view()
                if now != view:
                    view, since = now, time.monotonic()
        self.discovery = {
            "ready": ok,
            "wait_s": round(time.monotonic() - t0, 4),  # ready and settled
            "states_subscriptions": self.pub_states.get_subscription_count(),
            "command_publishers": self.sub_cmd.get_publisher_count(),
            "nodes": ["/".join(p for p in (ns.strip("/"), name) if p) for name, ns in self._other_nodes()],
        }
        return ok

    def _publish_step(self, reason: str | None) -> None:
        env, c = self.env, self.convert
        t = env.time
        self.pub_clock.publish(c.clock_msg(t))
        states = c.states_msg(env.vehicle_states(), env.policy_steps, t)
        self.pub_states.publish(states)
        if self.timeline is not None:
            self.timeline.add_states(states)
        self.states_wall[env.policy_steps] = time.monotonic()
        self.health.step_published(time.monotonic())
        self.pub_status.publish(c.status_msg(env.policy_steps, t, self.cfg.seed, env.crashed_ids(),
                                             env.cleared, reason))

    def _end_reason(self) -> str | None:
        if self.stop_reason is not None:
            return self.stop_reason
        if self.env.done_reason is not None:
            return self.env.done_reason
        if self.opts.max_steps is not None and self.env.policy_steps >= self.opts.max_steps:
            return "max_steps"
        return None

    def _commands_for_step(self) -> dict[str, float] | None:
        if self.cfg.mode == "idm":
            return None
        driving = self.env.driving_ids()
        if self.opts.sync == "lockstep":
            t0 = time.monotonic()
            self._spin_until(t0 + self.opts.step_timeout, lambda: self.buffer.complete(driving))
            self.wait_wall.append(time.monotonic() - t0)
            if self.stop_reason is not None:
                return None
            if not self.buffer.complete(driving):
                self.timeouts += 1
                self.consecutive_timeouts += 1
                self.logger.warning(
                    f"step {self.env.policy_steps}: no command for {self.buffer.missing(driving)} "
                    f"after {self.opts.step_timeout} s; using {self.opts.on_missing}")
                if self.consecutive_timeouts >= self.opts.max_timeouts:
                    self.request_stop("planner_timeout")
                    return None
            else:
                self.consecutive_timeouts = 0
        return self._apply_failsafe(driving)

    def _apply_failsafe(self, driving: list[str]) -> dict[str, float]:
        """Each driving vehicle's command, or its minimal-risk manoeuvre where it has no
        valid one (an old command must not carry it into a zone)."""
        vehicles = self.env.road.vehicles
        guard = failsafe.old_command_guard(vehicles, self.buffer.zones, self.cfg.dt)
        taken = self.buffer.take(driving, self.env.time, guard)
        lapsed = [v for v, a in taken.items() if a is None]
        mrm = failsafe.minimal_risk_accels(vehicles, lapsed, self.buffer.zones)
        for vid, action in mrm.items():
            self.mrm_phases[action.phase] += 1
            taken[vid] = action.accel
        return taken

    def run(self) -> dict:
        """Runs the episode and returns its summary."""
        wall0 = time.monotonic()
        map_msg = self.convert.map_msg(self.env.route_polylines(), 0.0)
        self.pub_map.publish(map_msg)
        if self.timeline is not None:
            self.timeline.add_map(map_msg)
        if not self._wait_for_graph() and self.stop_reason is None:
            self.request_stop("no_planner")
            self.logger.error(
                f"after {self.opts.wait_for_planner} s: {self.pub_states.get_subscription_count()} of "
                f"{self.opts.expect_subscribers} subscriptions to {topics.VEHICLE_STATES}, "
                f"{self.sub_cmd.get_publisher_count()} publisher(s) of "
                f"{topics.ACCELERATION_COMMANDS}, {len(self._other_nodes())} named nodes; not starting")
        period = self.cfg.dt / self.opts.realtime_factor
        loop0 = next_tick = time.monotonic()
        while True:
            reason = self._end_reason()
            self._publish_step(reason)
            if reason is not None:
                break
            t_step = time.monotonic()
            if self.opts.sync == "realtime":
                next_tick += period
                self._spin_until(next_tick)
            commands = self._commands_for_step()
            if self.stop_reason is not None:
                continue
            self.env.step(commands)
            self.step_wall.append(time.monotonic() - t_step)
        loop_s = time.monotonic() - loop0
        self._spin_until(time.monotonic() + self.opts.linger)
        if self.timeline is not None:
            self._render()
        return self.summary(reason, time.monotonic() - wall0, loop_s)

    def _render(self) -> None:
        from .render import VideoError, render_timeline

        t0 = time.monotonic()
        title = f"{self.cfg.n_vehicles} vehicles, seed {self.cfg.seed}"
        try:
            frames = render_timeline(self.timeline, self.opts.gif, title=title, dt=self.cfg.dt)
        except VideoError as e:
            self.logger.error(f"--gif {self.opts.gif}: {e}")
            self.render_info = {"error": str(e)}
            return
        self.render_info = {"frames": frames, "wall_s": round(time.monotonic() - t0, 4)}

    def summary(self, reason: str, wall_s: float, loop_s: float) -> dict:
        out = self.env.summary()
        out["end_reason"] = reason
        out["routes"] = [asdict(r) for r in self.env.route_polylines()]
        out["bridge"] = {
            "options": asdict(self.opts),
            "wall_s": wall_s,  # the whole run, discovery and linger included
            "discovery": self.discovery,
            "loop_wall_s": loop_s,  # from the first step's states to the last
            "timeouts": self.timeouts,
            "defaulted_commands": self.buffer.defaulted,
            "ignored_commands": dict(self.buffer.ignored),
            "command_messages": self.messages_in,
            **({"render": self.render_info} if self.timeline is not None else {}),
            "timing": self.timing_summary(),
            "step_wall_s": _stats(self.step_wall),
            "command_wait_s": _stats(self.wait_wall),
            # Per step, in step order (lock-step only for the waits), to the microsecond.
            "step_wall_samples_s": [round(x, 6) for x in self.step_wall],
            "command_wait_samples_s": [round(x, 6) for x in self.wait_wall],
        }
        return out

    def timing_summary(self) -> dict:
        """Deadlines and fail-safe of the episode (docs/TOPICS.md, "Timing")."""
        b = self.buffer
        return {
            "steps_missed": b.missed_steps,  # some vehicle had no command for that step
            "fresh_commands": b.fresh,
            "old_commands_applied": b.old_applied,
            "old_commands_refused": b.old_refused,
            "mrm_vehicle_steps": b.mrm_steps,
            "mrm_triggered": b.mrm_triggers,
            "mrm_phases": dict(self.mrm_phases),
            "command_age_s": _stats(b.ages),  # [s sim] at application
            "command_latency_s": _stats(self.latency_wall),  # [s wall] states -> commands
        }

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        if self.context.ok():
            self._rclpy.shutdown(context=self.context)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="v2x-bridge", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--vehicles", type=int, required=True, help="number of vehicles N")
    p.add_argument("--seed", type=int, default=0, help="episode seed (spawns)")
    p.add_argument("--mode", choices=("cav", "idm"), default="cav",
                   help="cav: planner's commands; idm: stock IDM vehicles, no commands")
    p.add_argument("--sync", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default: ROS_DOMAIN_ID)")
    p.add_argument("--max-steps", type=int, default=None, help="cap on policy steps")
    p.add_argument("--time-limit", type=float, default=40.0, help="episode time limit [s sim]")
    p.add_argument("--stop-on-crash", action="store_true", help="end the episode at the first crash")
    p.add_argument("--step-timeout", type=float, default=15.0, help="lock-step wait for commands [s wall]")
    p.add_argument("--max-timeouts", type=int, default=20,
                   help="consecutive timed-out steps before aborting")
    p.add_argument("--on-missing", choices=("mrm", "hold", "brake"), default="mrm",
                   help="for a vehicle without a valid command: minimal-risk manoeuvre, or the "
                        "unsafe baselines (hold the last command, brake)")
    p.add_argument("--brake", type=float, default=-3.0, help="default braking command [m/s^2]")
    p.add_argument("--realtime-factor", type=float, default=1.0, help="sim seconds per wall second")
    p.add_argument("--wait-for-planner", type=float, default=15.0,
                   help="wall seconds to wait for the planner to appear (cav mode)")
    p.add_argument("--expect-subscribers", type=int, default=1,
                   help="wait for this many subscriptions to the states (the graph's nodes) before step 0")
    p.add_argument("--settle", type=float, default=0.5,
                   help="wall seconds the graph must stay unchanged before step 0 (discovery settled)")
    p.add_argument("--linger", type=float, default=0.5, help="wall seconds to keep serving at the end")
    p.add_argument("--out", default=None, help="write the episode summary JSON here")
    p.add_argument("--gif", default=None,
                   help="draw the episode (groups, ranks, zones, negotiation) to this .gif, or .mp4 "
                        "with ffmpeg on PATH")
    p.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    return p.parse_args(argv)


def _write_json(path: str, data: dict) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(data, f, separators=(",", ":"))
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="[v2x-bridge] %(levelname)s %(message)s")
    if not os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        log.warning("FASTRTPS_DEFAULT_PROFILES_FILE is not set (launch_scripts/env.sh sets it): Fast DDS "
                    "announces this participant only every 3 s, and participants that start after it "
                    "learn of it up to 3 s late")
    domain = args.domain_id
    if domain is None and os.environ.get("ROS_DOMAIN_ID"):
        domain = int(os.environ["ROS_DOMAIN_ID"])
    try:
        sim_cfg = SimConfig(n_vehicles=args.vehicles, seed=args.seed, mode=args.mode,
                            time_limit=args.time_limit, stop_on_crash=args.stop_on_crash)
        opts = BridgeOptions(sync=args.sync, step_timeout=args.step_timeout,
                             max_timeouts=args.max_timeouts, on_missing=args.on_missing,
                             brake=args.brake, realtime_factor=args.realtime_factor,
                             max_steps=args.max_steps, wait_for_planner=args.wait_for_planner,
                             expect_subscribers=args.expect_subscribers, settle=args.settle,
                             linger=args.linger, gif=args.gif)
        bridge = Bridge(sim_cfg, opts, domain_id=domain)
    except (SimError, ValueError) as e:
        print(f"v2x-bridge: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: bridge.request_stop("interrupted"))
    try:
        summary = bridge.run()
    finally:
        bridge.close()
    if args.out:
        _write_json(args.out, summary)
    reason = summary["end_reason"]
    log.info("episode over: %s after %d steps (%.1f s sim, %.2f s wall); cleared %d, crashed %d",
             reason, summary["steps"], summary["sim_time"], summary["bridge"]["wall_s"],
             len(summary["cleared"]), len(summary["crashed"]))
    return EXIT_ABORTED if reason in ("planner_timeout", "no_planner", "interrupted") else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
