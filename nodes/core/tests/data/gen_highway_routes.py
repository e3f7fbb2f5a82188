"""Generate the route fixtures checked by `tests/highway_routes.rs`.

The reference is the rclpy bridge's simulation itself: the 12 route polylines of
`v2x_bridge.sim.CavIntersectionEnv(...).route_polylines()` (highway-env 1.12's
`intersection-v0` road, converted to the REP-103 `map` frame: x east, y north), with
their ids, entry, turn, exit, points, arc lengths, stop line and box exit.

Run it from the repository root with the project venv (`launch_scripts/setup.sh`):

    PYTHONPATH=bridge_py .venv/bin/python nodes/core/tests/data/gen_highway_routes.py

(any Python with the pinned highway-env and gymnasium of `bridge_py/requirements.txt`
works: `v2x_bridge.sim` needs no ROS). It overwrites `highway_routes.json` next to this
script. The output is deterministic (the road does not depend on the seed); commit both
files together.
"""

import json
import re
from importlib.metadata import version
from pathlib import Path

from v2x_bridge.sim import CavIntersectionEnv, SimConfig

OUT = Path(__file__).with_name("highway_routes.json")
SPACING = 1.0  # [m] between sampled points, the bridge's default


def main() -> None:
    env = CavIntersectionEnv(SimConfig(n_vehicles=1, seed=0))
    routes = [
        {
            "id": r.id,
            "entry": r.entry,
            "turn": r.turn,
            "exit": r.exit,
            "points": [[x, y] for x, y in zip(r.xs, r.ys)],
            "s": list(r.s),
            "stop_line_s": r.stop_line_s,
            "box_exit_s": r.box_exit_s,
        }
        for r in env.route_polylines(SPACING)
    ]
    env.close()
    doc = {
        "generator": "nodes/core/tests/data/gen_highway_routes.py",
        "highway_env": version("highway-env"),
        "frame": "map (REP-103): origin at the centre, x east, y north",
        "spacing": SPACING,
        "routes": routes,
    }
    text = json.dumps(doc, indent=1)
    # One point per line: collapse the innermost [x, y] arrays.
    text = re.sub(r"\[\s+([-\d.e]+),\s+([-\d.e]+)\s+\]", r"[\1, \2]", text)
    OUT.write_text(text + "\n")
    print(f"wrote {len(routes)} routes to {OUT}")


if __name__ == "__main__":
    main()
