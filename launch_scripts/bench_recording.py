#!/usr/bin/env python3
"""Step latency of the lock-step control loop with and without the recorder.

For each seed and each setting (recorder off / on), this runs one lock-step episode on a
private ROS domain and reads the bridge's per-step wall times from its episode summary:
- `--planner graph` (default): the whole node graph of launch.py (every Rust node, mode
  `--mode`, rule reasoner, and the bridge); "on" is launch.py's `--record`, the
  `recorder` recording every topic, started first and stopped last;
- `--planner trivial`: the bridge answered by a trivial in-process rclpy planner (every
  driving vehicle +1 m/s^2 below 9 m/s, else 0) and, when on, the `recorder` beside it.
Off and on alternate per seed, so that a drift in machine load hits both. Printed: the
command wait (states published -> every command of the step in) and the step wall time
(that plus the simulation step), pooled over all steps but step 0 (discovery and the
nodes' first frame; given apart), per setting and per seed.

Usage (after `source launch_scripts/env.sh` and a release build):
    python launch_scripts/bench_recording.py [--vehicles 8] [--seeds 0-4] [--max-steps 300]
        [--planner graph|trivial] [--mode iign]
"""

import argparse
import json
import math
import os
import pathlib
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "launch_scripts"))
from launch import Graph, GraphSpec  # noqa: E402


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = text.split("-", 1)
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


class TrivialPlanner:
    """Answers each state array at once with a fixed rule, on its own thread."""

    def __init__(self, domain: int):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from v2x_bridge import topics
        from v2x_msgs.msg import AccelerationCommand, AccelerationCommandArray, VehicleStateArray

        self._rclpy = rclpy
        self._cmd, self._cmds = AccelerationCommand, AccelerationCommandArray
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("bench_planner", context=self.context)
        self.pub = self.node.create_publisher(
            AccelerationCommandArray, topics.ACCELERATION_COMMANDS, topics.qos(topics.ACCELERATION_COMMANDS)
        )
        self.node.create_subscription(
            VehicleStateArray, topics.VEHICLE_STATES, self._on_states, topics.qos(topics.VEHICLE_STATES)
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def _on_states(self, msg):
        out = self._cmds(step=msg.step)
        out.commands = [
            self._cmd(
                vehicle_id=v.id,
                acceleration=1.0 if v.speed < 9.0 else 0.0,
                target_entry_time=math.nan,
                target_exit_time=math.nan,
            )
            for v in msg.vehicles
            if not v.crashed
        ]
        self.pub.publish(out)

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


def bag_messages(bin_dir: pathlib.Path, bag: pathlib.Path) -> int:
    """The message count of a finished bag (`v2x bag info`)."""
    info = subprocess.run([str(bin_dir / "v2x"), "bag", "info", str(bag), "--json"],
                          check=True, capture_output=True, text=True)
    summary = json.loads(info.stdout)
    if summary["truncated"] is not None:
        raise RuntimeError(f"the bag {bag} is not complete: {summary['truncated']}")
    return summary["message_count"]


def bridge_stats(out: pathlib.Path, what: str) -> dict:
    if not out.exists():
        raise RuntimeError(f"the bridge wrote no summary: {what}")
    summary = json.loads(out.read_text())
    if summary["bridge"]["timeouts"]:
        raise RuntimeError(f"{summary['bridge']['timeouts']} steps timed out: {what}")
    return summary["bridge"]


def trivial_episode(domain, vehicles, seed, max_steps, record, workdir, bin_dir) -> dict:
    pythonpath = os.pathsep.join(p for p in [str(ROOT / "bridge_py"), os.environ.get("PYTHONPATH", "")] if p)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), V2X_LOG="warn", PYTHONPATH=pythonpath)
    recorder = None
    bag = workdir / f"bag_{seed}"
    if record:
        recorder = subprocess.Popen(
            [str(bin_dir / "recorder"), "--output", str(bag)], env=env, stderr=subprocess.PIPE, text=True
        )
    planner = TrivialPlanner(domain)
    out = workdir / f"episode_{record}_{seed}.json"
    try:
        bridge = subprocess.run(
            [sys.executable, "-m", "v2x_bridge.node", "--domain-id", str(domain), "--vehicles", str(vehicles),
             "--seed", str(seed), "--mode", "cav", "--max-steps", str(max_steps), "--out", str(out),
             "--linger", "0.5", "--log-level", "warning"],
            env=env, check=False, timeout=600, capture_output=True, text=True,
        )
    finally:
        planner.close()
        if recorder is not None:
            recorder.send_signal(signal.SIGINT)
            _, err = recorder.communicate(timeout=60)
            if recorder.returncode != 0:
                raise RuntimeError(f"recorder failed: {err}")
    stats = bridge_stats(out, f"bridge exit {bridge.returncode}: {bridge.stderr[-2000:]}")
    stats["recorded_messages"] = bag_messages(bin_dir, bag) if record else 0
    return stats


def graph_episode(domain, vehicles, seed, max_steps, record, workdir, bin_dir, mode) -> dict:
    out = workdir / f"graph_{record}_{seed}.json"
    spec = GraphSpec(vehicles=vehicles, seed=seed, mode=mode, domain_id=domain, bin_dir=bin_dir,
                     log_dir=workdir / f"logs_{record}_{seed}", out=out,
                     bridge_args=["--linger", "0.2", "--max-steps", str(max_steps), "--log-level", "warning"],
                     record_dir=workdir / f"bags_{seed}" if record else None)
    with Graph(spec) as g:
        g.start()
        rc = g.wait(600)
    codes = g.stop()
    if rc != 0 or any(codes.values()):
        raise RuntimeError(f"episode failed: bridge {rc}, exits {codes}; logs in {g.log_dir}")
    stats = bridge_stats(out, f"logs in {g.log_dir}")
    stats["recorded_messages"] = bag_messages(bin_dir, spec.bag) if record else 0
    return stats


def pooled(samples: list[float]) -> dict:
    s = sorted(samples)
    pick = lambda q: s[min(len(s) - 1, int(q * len(s)))]
    return {"n": len(s), "mean_ms": 1e3 * statistics.fmean(s), "p50_ms": 1e3 * pick(0.5),
            "p95_ms": 1e3 * pick(0.95), "max_ms": 1e3 * s[-1]}


def row(runs: list[dict]) -> dict:
    """Pooled statistics of every step but step 0 of the runs, and step 0 apart."""
    return {
        "wait": pooled([x for b in runs for x in b["command_wait_samples_s"][1:]]),
        "step": pooled([x for b in runs for x in b["step_wall_samples_s"][1:]]),
        "step0_ms": [round(1e3 * b["step_wall_samples_s"][0], 1) for b in runs],
        "recorded": sum(b["recorded_messages"] for b in runs),
    }


def print_table(rows: dict) -> None:
    print("| recorder | steps | command wait mean / p50 / p95 / max (ms) | step mean / p50 / p95 / max (ms) "
          "| step 0 (ms) | messages recorded |")
    print("| --- | --- | --- | --- | --- | --- |")
    fmt = lambda st: " / ".join(f"{st[k]:.2f}" for k in ("mean_ms", "p50_ms", "p95_ms", "max_ms"))
    for label, r in rows.items():
        step0 = ", ".join(f"{x:g}" for x in r["step0_ms"])
        print(f"| {label} | {r['step']['n']} | {fmt(r['wait'])} | {fmt(r['step'])} | {step0} | {r['recorded']} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=8)
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--max-steps", type=int, default=300)
    ap.add_argument("--planner", choices=("graph", "trivial"), default="graph")
    ap.add_argument("--mode", default="iign", help="decision mode of the graph (--planner graph)")
    ap.add_argument("--domain-id", type=int, default=90 + os.getpid() % 60)
    ap.add_argument("--bin-dir", type=pathlib.Path, default=ROOT / "target" / "release")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "bridge_py"))
    seeds = parse_seeds(args.seeds)
    with tempfile.TemporaryDirectory(prefix="bench_rec_") as tmp:
        workdir = pathlib.Path(tmp)
        per = {False: [], True: []}
        per_seed = {}
        # Off and on alternate per seed, so that a drift in machine load hits both.
        for seed in seeds:
            for record in (False, True):
                t0 = time.monotonic()
                if args.planner == "graph":
                    b = graph_episode(args.domain_id, args.vehicles, seed, args.max_steps, record, workdir,
                                      args.bin_dir, args.mode)
                else:
                    b = trivial_episode(args.domain_id, args.vehicles, seed, args.max_steps, record, workdir,
                                        args.bin_dir)
                per[record].append(b)
                per_seed[f"seed {seed} {'on' if record else 'off'}"] = row([b])
                print(f"seed {seed} recorder {'on' if record else 'off'}: {len(b['step_wall_samples_s'])} steps, "
                      f"{time.monotonic() - t0:.1f} s, load {os.getloadavg()[0]:.2f}", file=sys.stderr, flush=True)
        rows = {"off": row(per[False]), "on": row(per[True])}
    print_table(rows)
    print()
    print_table(per_seed)
    print(json.dumps({"vehicles": args.vehicles, "seeds": seeds, "planner": args.planner, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
