#!/usr/bin/env python3
"""Step latency of the lock-step control loop with and without the recorder.

For each seed and each setting (recorder off / on), this runs one episode of the rclpy
bridge (`v2x_bridge.node`, lock-step, cav mode) on a private ROS domain, answered by a
trivial in-process rclpy planner (every driving vehicle gets +1 m/s^2 below 9 m/s, else
0), and, when on, the `recorder` binary recording every topic of the graph. The bridge
measures the wall time of each control step (publish states -> commands complete ->
simulate); its episode summary gives the per-step statistics: the table pools the means
over all steps and gives the median over the seeds of each episode's p50 and p95.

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
    pythonpath = os.pathsep.join(p for p in [str(ROOT / "bridge_py"), os.environ.get("PYTHONPATH", "")] if p)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), V2X_LOG="warn", PYTHONPATH=pythonpath)
    recorder = None
    recorded = 0
    if record:
        bag = workdir / f"bag_{seed}"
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
            info = subprocess.run([str(bin_dir / "v2x"), "bag", "info", str(bag), "--json"],
                                  check=True, capture_output=True, text=True)
            recorded = json.loads(info.stdout)["message_count"]
    if not out.exists():
        raise RuntimeError(f"the bridge wrote no summary ({bridge.returncode}): {bridge.stderr}")
    bridge_stats = json.loads(out.read_text())["bridge"]
    bridge_stats["recorded_messages"] = recorded
    return bridge_stats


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
        per = {False: [], True: []}
        # Off and on alternate per seed, so that a drift in machine load hits both.
        for seed in seeds:
            for record in (False, True):
                per[record].append(
                    episode(args.domain_id, args.vehicles, seed, args.max_steps, record, workdir, args.bin_dir)
                )
        for record, runs in per.items():
            stats = [b["step_wall_s"] for b in runs]
            n_total = sum(st["n"] for st in stats)
            rows[record] = {
                "steps": n_total,
                "mean_ms": 1e3 * sum(st["n"] * st["mean"] for st in stats) / n_total,
                "p50_ms": 1e3 * statistics.median(st["p50"] for st in stats),
                "p95_ms": 1e3 * statistics.median(st["p95"] for st in stats),
                "max_ms": 1e3 * max(st["max"] for st in stats),
                "wait_ms": 1e3 * statistics.fmean(b["command_wait_s"]["mean"] for b in runs),
                "recorded": sum(b["recorded_messages"] for b in runs),
            }
    print("| recorder | steps | mean (ms) | p50 (ms) | p95 (ms) | max (ms) | command wait mean (ms) | messages recorded |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for record, r in rows.items():
        print(
            f"| {'on' if record else 'off'} | {r['steps']} | {r['mean_ms']:.2f} | {r['p50_ms']:.2f} | "
            f"{r['p95_ms']:.2f} | {r['max_ms']:.2f} | {r['wait_ms']:.2f} | {r['recorded']} |"
        )
    print(json.dumps({"vehicles": args.vehicles, "seeds": seeds, "rows": {str(k): v for k, v in rows.items()}}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
