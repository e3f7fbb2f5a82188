"""Wall time of whole-graph lock-step episodes, and where it goes.

Runs episodes with launch.py's Graph (every Rust node + the bridge) and prints one row
per episode: the launcher's wall time to the end of the episode, the bridge's own parts
(start-up until the planner is found, step 0, the other steps), the outcome.

  source launch_scripts/env.sh
  python launch_scripts/bench_graph.py --vehicles 4,8 --seeds 0-2 --modes iign,ign,ivd
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launch import ROOT, Graph, GraphSpec  # noqa: E402


def span(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def run(vehicles: int, seed: int, mode: str, domain: int, bin_dir: Path, work: Path, linger: float) -> dict:
    out = work / f"{mode}_{vehicles}_{seed}.json"
    spec = GraphSpec(vehicles=vehicles, seed=seed, mode=mode, domain_id=domain, bin_dir=bin_dir,
                     log_dir=work / f"{mode}_{vehicles}_{seed}_logs", out=out,
                     bridge_args=["--linger", str(linger)])
    t0 = time.monotonic()
    with Graph(spec) as g:
        g.start()
        rc = g.wait(300)
    total = time.monotonic() - t0
    s = json.loads(out.read_text())
    b = s["bridge"]
    waits = b["command_wait_s"]
    steps_wall = b["loop_wall_s"]
    return {
        "mode": mode, "vehicles": vehicles, "seed": seed, "rc": rc, "end": s["end_reason"],
        "steps": s["steps"], "crashed": len(s["crashed"]), "cleared": len(s["cleared"]),
        "total_s": total,
        # From the bridge's start to its first step: Python start-up, highway-env, discovery.
        "bridge_start_s": total - steps_wall - linger - (g.timings.get("stop_s", 0.0)),
        "step0_s": waits.get("max", float("nan")) if s["steps"] else float("nan"),
        "loop_s": steps_wall,
        "wait_p50_ms": 1000 * waits.get("p50", float("nan")),
        "wait_p95_ms": 1000 * waits.get("p95", float("nan")),
        "timeouts": b["timeouts"],
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--vehicles", default="4,8")
    p.add_argument("--seeds", default="0")
    p.add_argument("--modes", default="iign")
    p.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID") or 0))
    p.add_argument("--bin-dir", type=Path, default=ROOT / "target" / "release")
    p.add_argument("--linger", type=float, default=0.1, help="bridge --linger [s]")
    p.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="v2x-bench-") as tmp:
        for mode in args.modes.split(","):
            for n in span(args.vehicles):
                for seed in span(args.seeds):
                    r = run(n, seed, mode, args.domain_id, args.bin_dir, Path(tmp), args.linger)
                    rows.append(r)
                    print(f"{mode:7} N={n} seed={seed}: {r['end']:14} steps {r['steps']:3} cleared {r['cleared']} "
                          f"crashed {r['crashed']} | total {r['total_s']:.2f} s = bridge start "
                          f"{r['bridge_start_s']:.2f} + steps {r['loop_s']:.2f} (step 0 {r['step0_s']:.3f}, "
                          f"wait p50 {r['wait_p50_ms']:.2f} ms p95 {r['wait_p95_ms']:.2f} ms) + linger/stop; "
                          f"timeouts {r['timeouts']}", flush=True)
    if len(rows) > 1:
        print(f"mean total {statistics.mean(r['total_s'] for r in rows):.2f} s over {len(rows)} episodes")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
