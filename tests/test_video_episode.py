"""The episode video of a real, recorded I&IGN episode: `v2x experiment --gif --record`
draws it live in the bridge and `v2x bag render` draws it again from the bag. Both have
one frame per second step (and the last), the renderer's size, and every vehicle in the
colour of the group the divider put it in at that step, where the bridge's summary says
it was (groups read independently, with `v2x bag negotiations`); and the two feeds give
the same frames."""

import json
import subprocess
from pathlib import Path

import pytest
from PIL import Image

pytest.importorskip("rclpy")
pytest.importorskip("v2x_msgs.msg")

from v2x_bridge.render import GROUP_RGB, Renderer  # noqa: E402
from v2x_bridge.timeline import MapView  # noqa: E402

NO_GROUP_RGB = (127, 127, 127)
EPISODE = "iign_n4_s2"


@pytest.fixture(scope="module")
def episode(tmp_path_factory, bin_dir, ros_env, domain_id):
    out = tmp_path_factory.mktemp("video_episode")
    cmd = [str(bin_dir / "v2x"), "experiment", "--methods", "iign", "--vehicles", "4", "--seeds", "2",
           "--jobs", "1", "--domain-base", str(domain_id + 5), "--out", str(out), "--record",
           "--gif", "iign:4:2"]
    done = subprocess.run(cmd, env=ros_env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-4000:]
    (line,) = (out / "episodes.jsonl").read_text().splitlines()
    assert json.loads(line)["failure"] is None, line
    return out / "episodes" / EPISODE


def _frames(path: Path) -> list[Image.Image]:
    with Image.open(path) as gif:
        frames = []
        for i in range(gif.n_frames):
            gif.seek(i)
            frames.append(gif.convert("RGB"))
        return frames


def _groups_by_step(bin_dir, bag: Path) -> dict[int, dict[str, int]]:
    done = subprocess.run([str(bin_dir / "v2x"), "bag", "negotiations", str(bag)], capture_output=True,
                          text=True, timeout=60, check=True)
    by_step = {}
    for line in done.stdout.splitlines():
        event = json.loads(line)
        if event["kind"] == "groups":
            m = event["message"]
            by_step[m["step"]] = {v: g["group_id"] for g in m["groups"] for v in g["vehicle_ids"]}
    return by_step


def _check_video(frames, summary, groups_by_step):
    steps = summary["steps"]  # states of steps 0..steps
    drawn = list(range(0, steps + 1, 2)) + ([steps] if steps % 2 else [])
    renderer = Renderer(MapView(4.0, 11.0, {}))  # the projection only
    assert len(frames) == len(drawn)
    assert {f.size for f in frames} == {renderer.size}
    checked = 0
    for frame, step in zip(frames, drawn):
        groups = max((s for s in groups_by_step if s <= step), default=None)
        for v in summary["vehicles"]:
            tr = v["trajectory"]
            at = [i for i, t in enumerate(tr["t"]) if round(t * 10) == step]
            if not at or (v["cleared_t"] is not None and v["cleared_t"] <= tr["t"][at[0]] + 1e-9):
                continue  # not on the road at that step
            gid = groups_by_step[groups].get(v["id"]) if groups is not None else None
            want = NO_GROUP_RGB if gid is None else GROUP_RGB[gid % len(GROUP_RGB)]
            px, py = renderer.to_px(tr["x"][at[0]], tr["y"][at[0]])
            assert frame.getpixel((round(px), round(py))) == want, (step, v["id"], gid)
            checked += 1
    assert checked > len(frames), checked  # most frames show several vehicles


def test_live_gif_shows_each_vehicle_in_its_group_colour(episode, bin_dir):
    summary = json.loads((episode / "episode.json").read_text())
    assert summary["bridge"]["render"]["frames"] > 0
    _check_video(_frames(episode / "episode.gif"), summary, _groups_by_step(bin_dir, episode / f"bag_{EPISODE}"))


def test_bag_render_draws_the_same_frames_as_the_live_feed(episode, bin_dir, tmp_path):
    out = tmp_path / "bag.gif"
    bag = episode / f"bag_{EPISODE}"
    done = subprocess.run([str(bin_dir / "v2x"), "bag", "render", str(bag), "--out", str(out),
                           "--title", "4 vehicles, seed 2"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    summary = json.loads((episode / "episode.json").read_text())
    frames = _frames(out)
    _check_video(frames, summary, _groups_by_step(bin_dir, bag))
    live = _frames(episode / "episode.gif")
    different = [i for i, (a, b) in enumerate(zip(frames, live)) if a.tobytes() != b.tobytes()]
    assert not different, f"frames {different} differ between the bag and the live feed"
