"""Writes the deterministic benchmark inputs of nodes/core/benches (see docs/BENCHMARKS.md).

* ``data/scene_{4,8,16,32}.json``: vehicles on the four approaches of a 4-way intersection
  in v2x's scene format (right-hand traffic, highway-env geometry: lanes 2 m either side of
  the axes, conflict box |x|, |y| <= 11 m). Approach vehicles are 5-90 m before the centre
  at 7-10 m/s; a few more are inside the box, on a right-turn arc (radius 9 m) or a
  left-turn arc (radius 13 m). Same-approach vehicles keep 8 m of headway and any two
  vehicles are at least 6 m apart.
* ``data/dense_16.json``: ``{"adj": ...}``, a dense random 16x16 direct influence matrix
  (every off-diagonal entry in (0.05, 1]) for the cumulative step alone.

Usage: ``python3 make_scenes.py`` (standard library only; output is byte-for-byte stable).
"""

import json
import math
import random
from pathlib import Path

DATA = Path(__file__).resolve().parent.parent / "data"

# Approach -> rotation (counter-clockwise, degrees) that maps the south approach onto it.
# South: x = +2 heading north; east: y = +2 heading west; north: x = -2 heading south;
# west: y = -2 heading east.
ROTATION = {"south": 0, "east": 90, "north": 180, "west": 270}
APPROACHES = ["south", "west", "north", "east"]
# Vehicles inside the box per scene size.
IN_BOX = {4: 1, 8: 2, 16: 3, 32: 4}
MIN_HEADWAY = 8.0
MIN_GAP = 6.0


def rotate(x, y, degrees):
    r = math.radians(degrees)
    c, s = round(math.cos(r)), round(math.sin(r))  # multiples of 90 degrees: exact
    return c * x - s * y, s * x + c * y


def on_approach(d, speed):
    """South approach, d metres before the centre."""
    return 2.0, -d, 0.0, speed


def on_turn(turn, t, speed):
    """South entry, fraction t in (0, 1) along the right- or left-turn arc."""
    if turn == "right":  # centre (11, -11), radius 9, clockwise from angle pi to pi/2
        a = math.pi - t * math.pi / 2
        return 11 + 9 * math.cos(a), -11 + 9 * math.sin(a), speed * math.sin(a), -speed * math.cos(a)
    # left: centre (-11, -11), radius 13, counter-clockwise from angle 0 to pi/2
    a = t * math.pi / 2
    return -11 + 13 * math.cos(a), -11 + 13 * math.sin(a), -speed * math.sin(a), speed * math.cos(a)


def far_enough(x, y, placed):
    return all(math.hypot(x - v["x"], y - v["y"]) >= MIN_GAP for v in placed)


def make_scene(n, rng):
    placed = []
    # In the box first: turning vehicles, entries round-robin from the south.
    for k in range(IN_BOX[n]):
        entry = APPROACHES[k % 4]
        turn = "left" if k % 2 == 0 else "right"
        while True:
            t = rng.uniform(0.2, 0.8)
            x, y, vx, vy = on_turn(turn, t, rng.uniform(7.0, 10.0))
            x, y = rotate(x, y, ROTATION[entry])
            vx, vy = rotate(vx, vy, ROTATION[entry])
            if far_enough(x, y, placed):
                break
        placed.append(vehicle(len(placed), x, y, vx, vy, entry, turn, in_box=True))
    # Then the approaches, round-robin.
    for k in range(n - IN_BOX[n]):
        entry = APPROACHES[k % 4]
        same_lane = [v["d"] for v in placed if v["entry"] == entry and "d" in v]
        while True:
            d = round(rng.uniform(5.0, 90.0), 1)
            x, y, vx, vy = on_approach(d, round(rng.uniform(7.0, 10.0), 2))
            x, y = rotate(x, y, ROTATION[entry])
            vx, vy = rotate(vx, vy, ROTATION[entry])
            if all(abs(d - e) >= MIN_HEADWAY for e in same_lane) and far_enough(x, y, placed):
                break
        v = vehicle(len(placed), x, y, vx, vy, entry, rng.choice(["left", "straight", "right"]))
        v["d"] = d
        placed.append(v)
    for v in placed:
        v.pop("d", None)
    return {"vehicles": placed}


def vehicle(index, x, y, vx, vy, entry, turn, in_box=False):
    r = lambda z: round(z, 3) + 0.0  # + 0.0 turns -0.0 into 0.0
    v = {"id": f"v{index}", "x": r(x), "y": r(y), "vx": r(vx), "vy": r(vy), "entry": entry, "turn": turn}
    if in_box:
        v["in_box"] = True
    return v


def dump_rows(key, rows):
    """One JSON object, one row or vehicle per line (diff-friendly)."""
    body = ",\n".join("  " + json.dumps(row) for row in rows)
    return f'{{"{key}": [\n{body}\n]}}\n'


def main():
    DATA.mkdir(exist_ok=True)
    for n in IN_BOX:
        scene = make_scene(n, random.Random(1000 + n))
        (DATA / f"scene_{n}.json").write_text(dump_rows("vehicles", scene["vehicles"]))
    rng = random.Random(16)
    adj = [[0.0 if i == j else round(rng.uniform(0.05, 1.0), 6) for j in range(16)] for i in range(16)]
    (DATA / "dense_16.json").write_text(dump_rows("adj", adj))


if __name__ == "__main__":
    main()
