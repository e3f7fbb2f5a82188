#!/usr/bin/env python3
"""Step latency of the lock-step control loop with and without the recorder.

For each seed and each setting (recorder off / on), this runs one episode of the rclpy
bridge (`v2x_bridge.node`, lock-step, cav mode) on a private ROS domain, answered by a
trivial in-process rclpy planner (every driving vehicle gets +1 m/s^2 below 9 m/s, else
0), and, when on, the `recorder` binary recording every topic of the graph. The bridge
measures the wall time of each control step (publish states -> commands complete ->
simulate); its episode summary gives the per-step statistics, which this script pools
over the seeds and prints as a Markdown table.

Usage (after `source launch_scripts/env.sh` and a release build):
    python launch_scripts/bench_recording.py [--vehicles 8] [--seeds 0-4] [--max-steps 200]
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

ROOT = pathlib.Path(__file__).resolve().parent.parent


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


def episode(domain, vehicles, seed, max_steps, record, workdir, bin_dir) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), V2X_LOG="warn")
    recorder = None
    if record:
        bag = workdir / f"bag_{seed}"
        recorder = subprocess.Popen(
            [str(bin_dir / "recorder"), "--output", str(bag)], env=env, stderr=subprocess.PIPE, text=True
        )
    planner = TrivialPlanner(domain)
    out = workdir / f"episode_{record}_{seed}.json"
    try:
        subprocess.run(
            [sys.executable, "-m", "v2x_bridge.node", "--domain-id", str(domain), "--vehicles", str(vehicles),
             "--seed", str(seed), "--mode", "cav", "--max-steps", str(max_steps), "--out", str(out),
             "--linger", "0.5", "--log-level", "warn"],
            env=env, check=False, timeout=600, capture_output=True, text=True,
        )
    finally:
        planner.close()
        if recorder is not None:
            recorder.send_signal(signal.SIGINT)
            _, err = recorder.communicate(timeout=60)
            if recorder.returncode != 0:
                raise RuntimeError(f"recorder failed: {err}")
    summary = json.loads(out.read_text())
    return summary["bridge"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", type=int, default=8)
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--max-steps", type=int, default=200)
    ap.add_argument("--domain-id", type=int, default=90 + os.getpid() % 60)
    ap.add_argument("--bin-dir", type=pathlib.Path, default=ROOT / "target" / "release")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "bridge_py"))
    seeds = parse_seeds(args.seeds)
    rows = {}
    with tempfile.TemporaryDirectory(prefix="bench_rec_") as tmp:
        workdir = pathlib.Path(tmp)
        for record in (False, True):
            pooled, waits, steps = [], [], 0
            for seed in seeds:
                b = episode(args.domain_id, args.vehicles, seed, args.max_steps, record, workdir, args.bin_dir)
                st = b["step_wall_s"]
                # Pool the per-episode means weighted by their step counts; keep the
                # per-episode p50/p95 for the spread.
                pooled.append((st["n"], st["mean"], st["p50"], st["p95"], st["max"]))
                waits.append(b["command_wait_s"]["mean"])
                steps += st["n"]
            n_total = sum(p[0] for p in pooled)
            rows[record] = {
                "steps": steps,
                "mean_ms": 1e3 * sum(p[0] * p[1] for p in pooled) / n_total,
                "p50_ms": 1e3 * statistics.median(p[2] for p in pooled),
                "p95_ms": 1e3 * statistics.median(p[3] for p in pooled),
                "max_ms": 1e3 * max(p[4] for p in pooled),
                "wait_ms": 1e3 * statistics.fmean(waits),
            }
    print(f"| recorder | steps | mean (ms) | p50 (ms) | p95 (ms) | max (ms) | command wait mean (ms) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for record, r in rows.items():
        print(
            f"| {'on' if record else 'off'} | {r['steps']} | {r['mean_ms']:.2f} | {r['p50_ms']:.2f} | "
            f"{r['p95_ms']:.2f} | {r['max_ms']:.2f} | {r['wait_ms']:.2f} |"
        )
    print(json.dumps({"vehicles": args.vehicles, "seeds": seeds, "rows": {str(k): v for k, v in rows.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
