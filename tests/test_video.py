"""The episode video without ROS: the timeline a feed fills and the frames the renderer
draws from it (sim states, hand-made division, orders, records and commands), and `v2x
bag render`'s bad input. The recorded-episode checks are in test_video_episode.py."""

import dataclasses
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace as NS

import pytest
from PIL import Image

from v2x_bridge.render import GROUP_RGB, NO_GROUP, Renderer, palette, render_timeline
from v2x_bridge.sim import CavIntersectionEnv, SimConfig
from v2x_bridge.timeline import (LEVEL_INTER_GROUP, LEVEL_INTRA_GROUP, SOURCE_INTER_GROUP,
                                 SOURCE_INTRA_GROUP, Timeline)

STEPS = 25  # states of steps 0..25
DIVISIONS = {0: (1, [["cav0", "cav2"], ["cav1", "cav3"]]), 12: (2, [["cav0", "cav1", "cav2", "cav3"]])}


def _stamp(t):
    return NS(header=NS(stamp=NS(sec=int(t), nanosec=round((t - int(t)) * 1e9))))


def _msg(t, **fields):
    m = _stamp(t)
    m.__dict__.update(fields)
    return m


def _order(division, source, ids, decided_by=""):
    return NS(division_id=division, source=source, decided_by=decided_by,
              entries=[NS(vehicle_id=v, group_id=0) for v in ids])


def _record(t, division, level, group, rnd, settled, fallback):
    return _msg(t, division_id=division, level=level, group_id=group, round=rnd, settled=settled,
                fallback=fallback)


@pytest.fixture(scope="module")
def episode():
    """A 4-vehicle sim run for STEPS steps, fed to a Timeline as the graph would send it:
    division 1 (two groups, the RSU's global order) from step 0, division 2 (one group, a
    group order only) from step 12; records; commands naming one zone per vehicle."""
    env = CavIntersectionEnv(SimConfig(n_vehicles=4, seed=3))
    tl = Timeline()
    routes = env.route_polylines()
    tl.add_map(NS(lane_width=4.0, box_half_size=11.0, routes=[
        NS(id=r.id, points=[NS(x=x, y=y) for x, y in zip(r.xs, r.ys)], stop_line_s=r.stop_line_s,
           box_exit_s=r.box_exit_s) for r in routes]))
    division = None
    for step in range(STEPS + 1):
        t = env.time
        states = env.vehicle_states()
        tl.add_states(_msg(t, step=step, vehicles=[
            NS(id=s.id, x=s.x, y=s.y, heading=s.heading, length=5.0, width=2.0, route_id=s.route_id,
               crashed=s.crashed) for s in states]))
        if step in DIVISIONS:
            division, groups = DIVISIONS[step]
            if division == 1:
                tl.add_pass_order(_order(1, SOURCE_INTER_GROUP, ["cav2", "cav0", "cav3", "cav1"]))
                tl.add_record(_record(t, 1, LEVEL_INTRA_GROUP, 0, 1, True, False))
                tl.add_record(_record(t, 1, LEVEL_INTER_GROUP, 0, 1, False, False))
                tl.add_record(_record(t, 1, LEVEL_INTER_GROUP, 0, 2, True, True))
            else:
                tl.add_local_order(_order(2, SOURCE_INTRA_GROUP, ["cav3", "cav1", "cav0", "cav2"], "cav0"))
                tl.add_record(_record(t, 2, LEVEL_INTRA_GROUP, 0, 3, True, False))
        tl.add_groups(NS(step=step, division_id=division, groups=[
            NS(group_id=g, vehicle_ids=ids) for g, ids in enumerate(groups)]))
        tl.add_commands(NS(step=step, commands=[
            NS(vehicle_id=s.id, zone_entry_s=[100.0], zone_exit_s=[110.0]) for s in states]))
        if step < STEPS:
            env.step({v: 0.5 for v in env.driving_ids()})
    return tl


def test_frames_say_the_division_the_order_in_force_and_the_outcome(episode):
    frames = {f.step: f for f in episode.frames(every=1)}
    f = frames[5]
    assert (f.division_id, f.order_kind, f.order_division) == (1, "global", 1)
    assert {c.id: (c.group, c.rank) for c in f.cars} == {
        "cav0": (0, 2), "cav1": (1, 4), "cav2": (0, 1), "cav3": (1, 3)}
    assert [o.text() for o in f.outcomes] == ["V2V g0: consensus in 1 round",
                                              "V2I (RSU): fallback after 2 rounds"]
    assert len(f.zones) == 4 and {z.group for z in f.zones} == {0, 1}
    f = frames[12]  # no global order for the new division: the planner keeps division 1's
    assert (f.division_id, f.order_kind, f.order_division) == (2, "global", 1)
    assert {c.id: c.rank for c in f.cars} == {"cav2": 1, "cav0": 2, "cav3": 3, "cav1": 4}
    assert [o.text() for o in f.outcomes] == ["V2V g0: consensus in 3 rounds"]
    # Without global orders (IGN) the group orders are in force.
    frames = {f.step: f for f in dataclasses.replace(episode, globals={}).frames()}
    assert (frames[5].order_kind, {c.rank for c in frames[5].cars}) == ("none", {None})
    f = frames[12]
    assert (f.division_id, f.order_kind, f.order_division, f.global_order) == (2, "group", 2, ())
    assert {c.id: c.rank for c in f.cars} == {"cav3": 1, "cav1": 2, "cav0": 3, "cav2": 4}


def test_frame_steps_are_every_nth_and_the_last(episode):
    assert episode.frame_steps(2) == list(range(0, STEPS + 1, 2)) + [STEPS]
    assert episode.frame_steps(5) == list(range(0, STEPS + 1, 5))
    with pytest.raises(ValueError):
        episode.frame_steps(0)


def test_vehicles_are_drawn_in_their_group_colour_where_they_are(episode, tmp_path):
    out = tmp_path / "ep.gif"
    n = render_timeline(episode, out, every=2, title="test")
    renderer = Renderer(episode.map)
    with Image.open(out) as gif:
        assert (gif.n_frames, gif.size) == (n, renderer.size) == (len(episode.frame_steps(2)), (1040, 720))
        for i, view in enumerate(episode.frames(every=2)):
            gif.seek(i)
            rgb = gif.convert("RGB")
            for car in view.cars:
                px, py = renderer.to_px(car.x, car.y)
                assert rgb.getpixel((round(px), round(py))) == GROUP_RGB[car.group], (i, car)


def test_a_vehicle_in_no_group_is_grey(episode):
    view = next(episode.frames())
    lone = dataclasses.replace(view.cars[0], group=None, rank=None)
    renderer = Renderer(episode.map)
    img = renderer.draw(dataclasses.replace(view, cars=(lone,)))
    px, py = renderer.to_px(lone.x, lone.y)
    assert img.getpixel((round(px), round(py))) == NO_GROUP
    assert tuple(palette()[3 * NO_GROUP:3 * NO_GROUP + 3]) == (127, 127, 127)


def _one_line_exit_2(done):
    assert done.returncode == 2, (done.returncode, done.stderr)
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    return lines[0]


@pytest.fixture(scope="module")
def v2x():
    path = Path(os.environ.get("V2X_BIN_DIR", Path(__file__).resolve().parents[1] / "target" / "release")) / "v2x"
    if not path.exists():
        pytest.fail(f"no {path}: run `cargo build --release --workspace` first")
    return str(path)


def test_bag_render_bad_input_is_one_line_and_exit_2(v2x, tmp_path):
    run = lambda *args, **kw: subprocess.run([v2x, "bag", "render", *args], capture_output=True, text=True,
                                             timeout=60, **kw)
    assert "no such bag" in _one_line_exit_2(run(str(tmp_path / "nope"), "--out", str(tmp_path / "v.gif")))
    (tmp_path / "empty").mkdir()
    assert "not a bag" in _one_line_exit_2(run(str(tmp_path / "empty"), "--out", str(tmp_path / "v.gif")))
    assert ".gif or .mp4" in _one_line_exit_2(run(str(tmp_path / "empty"), "--out", str(tmp_path / "v.avi")))
    assert "no directory" in _one_line_exit_2(run(str(tmp_path / "empty"), "--out", str(tmp_path / "d/v.gif")))
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "bad_0.mcap").write_bytes(b"not an mcap file")
    assert "cannot read" in _one_line_exit_2(run(str(tmp_path / "bad"), "--out", str(tmp_path / "v.gif")))
    assert "every" in _one_line_exit_2(run(str(tmp_path / "bad"), "--out", str(tmp_path / "v.gif"),
                                           "--every", "0"))
    assert "cannot start the renderer" in _one_line_exit_2(
        run(str(tmp_path / "bad"), "--out", str(tmp_path / "v.gif"), "--renderer", str(tmp_path / "none")))
    # No ffmpeg on PATH (only the venv's scripts): .mp4 is refused before any reading.
    venv_bin = str(Path(shutil.which("v2x-render") or sys.executable).parent)
    if shutil.which("ffmpeg", path=venv_bin) is None:
        line = _one_line_exit_2(run(str(tmp_path / "empty"), "--out", str(tmp_path / "v.mp4"),
                                    env={**os.environ, "PATH": venv_bin}))
        assert "needs ffmpeg" in line
    assert not any(tmp_path.glob("v.*"))


def test_mp4_frames_are_piped_to_ffmpeg_as_rgb(episode, tmp_path, monkeypatch):
    """Our side of the MP4 path, with a stand-in ffmpeg that keeps the raw frames it is
    piped (the real encoder is not installed here): frame size and count as announced,
    and a failing encoder is a VideoError naming its last line."""
    from v2x_bridge.render import VideoError

    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text('#!/bin/sh\nfor a; do last="$a"; done\n'
                    'echo "$@" > "$last.args"\ncat > "$last"\n')
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:{os.environ['PATH']}")
    out = tmp_path / "ep.mp4"
    n = render_timeline(episode, out, every=5)
    args = (tmp_path / "ep.mp4.args").read_text().split()
    assert args[args.index("-s") + 1] == "1040x720" and args[args.index("-r") + 1] == "2.0"
    assert n == len(episode.frame_steps(5)) and out.stat().st_size == n * 1040 * 720 * 3
    fake.write_text('#!/bin/sh\necho "Unknown encoder libx264" >&2\nexit 1\n')  # reads nothing
    with pytest.raises(VideoError, match="ffmpeg failed: Unknown encoder libx264"):
        render_timeline(episode, tmp_path / "bad.mp4", every=5)
