"""Stock-IDM baseline in-process (no ROS): collision episodes per vehicle count.

    python -m v2x_bridge.baseline --vehicles 2,4,8 --seeds 0-9

Prints one line per vehicle count, and with ``--json`` one object per episode.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from .sim import CavIntersectionEnv, SimConfig, SimError


def parse_list(text: str) -> list[int]:
    """``"2,4,8"`` or ``"0-9"`` or a mix (``"0-3,7"``) as a list of ints."""
    out: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.partition("-")
        try:
            out.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a list of integers or ranges: {text!r}") from None
    return out


def run_episode(n: int, seed: int, **cfg) -> dict:
    env = CavIntersectionEnv(SimConfig(n_vehicles=n, seed=seed, mode="idm", **cfg))
    t0 = time.monotonic()
    while not env.done:
        env.step()
    return {"vehicles": n, "seed": seed, "collision": bool(env.crashes), "crashed": env.crashed_ids(),
            "cleared": len(env.cleared), "end": env.done_reason, "sim_time": env.time,
            "wall_s": round(time.monotonic() - t0, 3)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m v2x_bridge.baseline", description=__doc__.split("\n\n")[0])
    p.add_argument("--vehicles", type=parse_list, default=[2, 4, 8])
    p.add_argument("--seeds", type=parse_list, default=list(range(10)))
    p.add_argument("--simulation-frequency", type=int, default=20)
    p.add_argument("--json", action="store_true", help="also print every episode as JSON")
    args = p.parse_args(argv)
    try:
        for n in args.vehicles:
            eps = [run_episode(n, s, simulation_frequency=args.simulation_frequency) for s in args.seeds]
            if args.json:
                for e in eps:
                    print(json.dumps(e))
            hit = [e["seed"] for e in eps if e["collision"]]
            stuck = [e["seed"] for e in eps if e["end"] == "time_limit"]
            print(f"{n} vehicles: collision in {len(hit)}/{len(eps)} episodes (seeds {hit}); "
                  f"time limit reached in {len(stuck)} (seeds {stuck})")
    except SimError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
