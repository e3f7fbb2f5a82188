"""The episode video: one top-down renderer for both feeds (the live bridge, a bag).

It draws a :class:`~v2x_bridge.timeline.FrameView`: the map's lanes and conflict box,
each vehicle coloured by its group with its id and rank in the order in force, the
conflict zones ahead of each vehicle (from the planner's commands), and a side panel
with the time, the division, the order in force, the last negotiation outcome and a
legend. Frames are palette images drawn with fixed indices, so a GIF needs no colour
quantisation (the cost that matters at the end of an episode) and a pixel's index says
which colour it is. An MP4 is encoded by ``ffmpeg`` when it is on ``PATH``.
"""

from __future__ import annotations

import functools
import math
import shutil
import subprocess
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

from .timeline import FrameView, MapView, Timeline

MAP_PX = 720  # the map panel is MAP_PX x MAP_PX
PANEL_PX = 320  # the side panel's width
HALF_EXTENT_M = 95.0  # the map panel shows |x|, |y| <= this (spawns reach 91 m)
INSET_PX = 288  # the zoomed view of the box, in the map panel's north-west corner
INSET_HALF_EXTENT_M = 17.0
FORMATS = (".gif", ".mp4")

# Palette indices.
BG, ROAD, MARK, ROUTE, BOX, TEXT, WHITE, CRASH, NO_GROUP, DIM, NO_GROUP_TINT = range(11)
GROUP0 = 16  # GROUP0 + i: group i's colour (mod len(GROUP_RGB)); TINT0 + i: its zone tint
GROUP_RGB = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189),
             (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207))
TINT0 = GROUP0 + len(GROUP_RGB)
_BASE_RGB = ((236, 236, 228), (196, 196, 196), (250, 250, 250), (168, 168, 168), (70, 70, 70),
             (20, 20, 20), (255, 255, 255), (214, 39, 40), (127, 127, 127), (105, 105, 105),
             (170, 170, 170))


def _tint(rgb: tuple[int, int, int], share: float = 0.45) -> tuple[int, ...]:
    road = _BASE_RGB[ROAD]
    return tuple(round(share * c + (1 - share) * r) for c, r in zip(rgb, road))


def palette() -> list[int]:
    """The RGB palette of every frame: 32 entries, so a GIF takes 5 bits per pixel
    without Pillow's palette optimisation (a histogram of every frame)."""
    entries = list(_BASE_RGB) + [(0, 0, 0)] * (GROUP0 - len(_BASE_RGB))
    entries += list(GROUP_RGB) + [_tint(c) for c in GROUP_RGB]
    assert len(entries) == 32
    return [c for rgb in entries for c in rgb]


def group_index(group: int | None) -> int:
    """The palette index a vehicle of ``group`` is filled with."""
    return NO_GROUP if group is None else GROUP0 + group % len(GROUP_RGB)


def tint_index(group: int | None) -> int:
    return NO_GROUP_TINT if group is None else TINT0 + group % len(GROUP_RGB)


class View:
    """A square window onto the map: ``size`` px showing |x|, |y| <= ``half_extent`` m
    around the centre."""

    def __init__(self, size: int, half_extent: float):
        self.size, self.scale = size, size / (2 * half_extent)

    def to_px(self, x: float, y: float) -> tuple[float, float]:
        return self.size / 2 + x * self.scale, self.size / 2 - y * self.scale

    def line(self, draw, points, fill, width_m: float | None = None, width_px: int = 1) -> None:
        width = max(1, round(width_m * self.scale)) if width_m is not None else width_px
        draw.line([self.to_px(x, y) for x, y in points], fill=fill, width=width, joint="curve")


@functools.lru_cache(maxsize=8)
def _font(size: int) -> ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


@functools.lru_cache(maxsize=4096)
def _text_mask(text: str, size: int) -> tuple[Image.Image, int, int]:
    """``text`` (lines apart by newlines) as a 1-bit mask, with the offset of its ink from
    the drawing origin. Rendered once: the same labels and panel lines come back on
    almost every frame, and text is the dearest thing drawn."""
    font = _font(size)
    probe = ImageDraw.Draw(Image.new("1", (1, 1)))
    left, top, right, bottom = probe.multiline_textbbox((0, 0), text, font=font, spacing=1)
    mask = Image.new("1", (max(1, right - left), max(1, bottom - top)), 0)
    draw = ImageDraw.Draw(mask)
    draw.fontmode = "1"
    draw.multiline_text((-left, -top), text, fill=1, font=font, spacing=1)
    return mask, left, top


def put_text(img: Image.Image, xy: tuple[float, float], text: str, size: int, fill: int) -> None:
    """Draws ``text`` in palette colour ``fill`` as ``ImageDraw.text`` would at ``xy``."""
    mask, left, top = _text_mask(text, size)
    x, y = round(xy[0]) + left, round(xy[1]) + top
    img.paste(fill, (x, y, x + mask.width, y + mask.height), mask)


def text_size(text: str, size: int) -> tuple[int, int, int, int]:
    """(left, top, width, height) of the ink of ``text`` drawn at the origin."""
    mask, left, top = _text_mask(text, size)
    return left, top, mask.width, mask.height


def band(view: View, points: list[tuple[float, float]], half_width: float) -> list[tuple[float, float]]:
    """The polygon (pixels) of a strip ``half_width`` m to each side of a polyline."""
    left, right = [], []
    for i, (x, y) in enumerate(points):
        xa, ya = points[max(i - 1, 0)]
        xb, yb = points[min(i + 1, len(points) - 1)]
        dx, dy = xb - xa, yb - ya
        n = math.hypot(dx, dy) or 1.0
        nx, ny = -dy / n * half_width, dx / n * half_width
        left.append(view.to_px(x + nx, y + ny))
        right.append(view.to_px(x - nx, y - ny))
    return left + right[::-1]


class VideoError(Exception):
    """A video that cannot be written (format, encoder, output path)."""


def check_output(path: str | Path) -> str:
    """The output's format (".gif" or ".mp4"), or :class:`VideoError` when it cannot be
    written: another extension, a missing directory, an MP4 without ``ffmpeg``."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise VideoError(f"the video must end in .gif or .mp4, got {str(path)!r}")
    if not path.parent.is_dir():
        raise VideoError(f"no directory {str(path.parent)!r} for {str(path)!r}")
    if ext == ".mp4" and shutil.which("ffmpeg") is None:
        raise VideoError("writing .mp4 needs ffmpeg on PATH and there is none; write a .gif instead")
    return ext


class Renderer:
    """Draws frames of one map: the whole map, with a zoomed view of the conflict box in
    its north-west corner. :meth:`to_px` is the whole map's projection."""

    def __init__(self, map_view: MapView, title: str = ""):
        self.map = map_view
        self.title = title
        self.view = View(MAP_PX, HALF_EXTENT_M)
        self.inset = View(INSET_PX, INSET_HALF_EXTENT_M)
        self.inset_at = (8, 8)
        self.size = (MAP_PX + PANEL_PX, MAP_PX)
        self.background = self._background()
        self.inset_background = self._map_layer(self.inset, zoomed=True)

    def to_px(self, x: float, y: float) -> tuple[float, float]:
        """Pixel of the map point (x east, y north, metres) in the whole map's view."""
        return self.view.to_px(x, y)

    def _map_layer(self, view: View, zoomed: bool = False) -> Image.Image:
        """The static map in ``view``: lanes, centre lines, stop lines, the conflict box."""
        img = Image.new("P", (view.size, view.size), BG)
        img.putpalette(palette())
        draw = ImageDraw.Draw(img)
        m, lw = self.map, self.map.lane_width
        for r in m.routes.values():  # the road surface: every lane at its width
            draw.polygon(band(view, list(zip(r.xs, r.ys)), lw / 2), fill=ROAD)
        for r in m.routes.values():  # the paths through the box
            view.line(draw, r.between(r.stop_line_s, r.box_exit_s), ROUTE)
        # The centre line of each arm (between its inbound and outbound lanes), dashed.
        b = m.box_half_size
        for sx, sy in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            d = b
            while d < HALF_EXTENT_M:
                view.line(draw, [(sx * d, sy * d), (sx * (d + 3), sy * (d + 3))], MARK, width_px=2)
                d += 6
        for r in m.routes.values():  # stop lines across the inbound lanes
            x, y = r.point_at(r.stop_line_s)
            x0, y0 = r.point_at(r.stop_line_s - 1.0)
            ux, uy = x - x0, y - y0
            n = math.hypot(ux, uy) or 1.0
            px, py = -uy / n * lw / 2, ux / n * lw / 2
            view.line(draw, [(x - px, y - py), (x + px, y + py)], MARK, width_px=3)
        corners = [(-b, -b), (b, -b), (b, b), (-b, b), (-b, -b)]
        for (xa, ya), (xb, yb) in zip(corners, corners[1:]):  # the conflict box, dashed
            steps = 11
            for i in range(0, steps, 2):
                f0, f1 = i / steps, (i + 1) / steps
                view.line(draw, [(xa + f0 * (xb - xa), ya + f0 * (yb - ya)),
                                 (xa + f1 * (xb - xa), ya + f1 * (yb - ya))], BOX, width_px=2)
        if zoomed:
            draw.rectangle((0, 0, view.size - 1, view.size - 1), outline=BOX, width=2)
            put_text(img, (6, 4), "conflict box, zoomed", 11, DIM)
        return img

    def _background(self) -> Image.Image:
        img = Image.new("P", self.size, WHITE)
        img.putpalette(palette())
        img.paste(self._map_layer(self.view), (0, 0))
        draw = ImageDraw.Draw(img)
        draw.line([(MAP_PX, 0), (MAP_PX, MAP_PX)], fill=BOX, width=1)
        self._legend(img, draw)
        return img

    def _legend(self, img: Image.Image, draw) -> None:
        x, y = MAP_PX + 16, MAP_PX - 118
        put_text(img, (x, y), "Legend", 12, TEXT)
        rows = (("car", "vehicle: colour = its group,", "label = id #rank in the order in force"),
                ("grey", "vehicle in no group", ""),
                ("crash", "crashed vehicle", ""),
                ("zone", "conflict zone ahead of a vehicle", "(planner's commands), group tint"),
                ("box", "conflict box", ""))
        y += 18
        for kind, text, more in rows:
            sw = (x, y + 2, x + 18, y + 10)
            if kind == "car":
                draw.rectangle(sw, fill=GROUP0, outline=TEXT)
            elif kind == "grey":
                draw.rectangle(sw, fill=NO_GROUP, outline=TEXT)
            elif kind == "crash":
                draw.rectangle(sw, fill=GROUP0 + 1, outline=CRASH, width=2)
            elif kind == "zone":
                draw.rectangle(sw, fill=TINT0)
            else:
                for i in range(0, 18, 6):
                    draw.line([(x + i, y + 6), (x + i + 3, y + 6)], fill=BOX, width=2)
            put_text(img, (x + 26, y), text, 11, TEXT)
            y += 14
            if more:
                put_text(img, (x + 26, y), more, 11, TEXT)
                y += 14

    def draw(self, frame: FrameView) -> Image.Image:
        """The frame as a palette image (:func:`palette`) of :attr:`size`."""
        img = self.background.copy()
        self._scene(img, self.view, frame)
        inset = self.inset_background.copy()
        self._scene(inset, self.inset, frame)
        img.paste(inset, self.inset_at)
        self._panel(img, frame)
        return img

    def _scene(self, img: Image.Image, view: View, frame: FrameView) -> None:
        """Zones, labels and vehicles of ``frame`` in ``view``; vehicles last, on top."""
        draw = ImageDraw.Draw(img)
        half = 0.4 * self.map.lane_width
        for z in frame.zones:
            route = self.map.routes.get(z.route_id)
            if route is not None:
                draw.polygon(band(view, route.between(z.entry_s, z.exit_s), half), fill=tint_index(z.group))
        for car in frame.cars:
            self._label(img, draw, view, car)
        for car in frame.cars:
            self._car(draw, view, car)

    @staticmethod
    def _corners(view: View, car) -> list[tuple[float, float]]:
        c, s = math.cos(car.heading), math.sin(car.heading)
        hl, hw = car.length / 2, car.width / 2
        return [view.to_px(car.x + dx * c - dy * s, car.y + dx * s + dy * c)
                for dx, dy in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))]

    def _car(self, draw, view: View, car) -> None:
        corners = self._corners(view, car)
        draw.polygon(corners, fill=group_index(car.group), outline=TEXT)
        if car.crashed:
            draw.polygon(corners, outline=CRASH, width=3)
            draw.line([corners[0], corners[2]], fill=CRASH, width=2)
            draw.line([corners[1], corners[3]], fill=CRASH, width=2)

    def _label(self, img: Image.Image, draw, view: View, car) -> None:
        """Id and rank beside the vehicle, on its right (off the road on an approach)."""
        nx, ny = math.sin(car.heading), -math.cos(car.heading)  # right of the heading
        off = car.width / 2 + 1.2
        px, py = view.to_px(car.x + nx * off, car.y + ny * off)
        text = car.id if car.rank is None else f"{car.id}\n#{car.rank}"
        left, top, w, h = text_size(text, 11)
        w, h = w + 4, h + 2
        if abs(nx) >= abs(ny):  # beside: right or left of the anchor point
            x0, y0 = (px if nx > 0 else px - w), py - h / 2
        else:  # below (map south) or above
            x0, y0 = px - w / 2, (py if ny < 0 else py - h)
        draw.rectangle((x0, y0, x0 + w, y0 + h), fill=WHITE, outline=group_index(car.group))
        put_text(img, (x0 + 2 - left, y0 + 1 - top), text, 11, TEXT)

    def _panel(self, img: Image.Image, f: FrameView) -> None:
        draw = ImageDraw.Draw(img)
        x, y = MAP_PX + 16, 12
        if self.title:
            put_text(img, (x, y), self.title, 17, TEXT)
            y += 26
        crashed = sum(c.crashed for c in f.cars)
        put_text(img, (x, y), f"t = {f.t:.1f} s    step {f.step}", 17, TEXT)
        y += 24
        put_text(img, (x, y), f"{len(f.cars)} on the road, {crashed} crashed", 12, DIM)
        y += 26
        if f.division_id is None:
            put_text(img, (x, y), "Division: none yet", 12, TEXT)
            y += 20
        else:
            put_text(img, (x, y), f"Division {f.division_id}: {len(f.groups)} group(s)", 12, TEXT)
            y += 18
            for gid, members in sorted(f.groups.items()):
                draw.rectangle((x, y + 2, x + 12, y + 12), fill=group_index(gid), outline=TEXT)
                for i, line in enumerate(_wrap(", ".join(members), 40)):
                    put_text(img, (x + 20, y), (f"g{gid}: " if i == 0 else "      ") + line, 11, TEXT)
                    y += 14
                y += 2
        y += 10
        kinds = {"global": "the RSU's global order", "group": "each group's order (V2V)",
                 "own": "each vehicle's own order (IVD)", "none": "none yet"}
        head = "Order in force: " + kinds[f.order_kind]
        if f.order_division is not None and f.order_division != f.division_id:
            head += f" (of division {f.order_division})"
        put_text(img, (x, y), head, 12, TEXT)
        y += 18
        if f.global_order:
            for line in _wrap(" > ".join(f.global_order), 44):
                put_text(img, (x + 8, y), line, 11, TEXT)
                y += 14
        elif f.order_kind != "none":
            put_text(img, (x + 8, y), "ranks: #n beside each vehicle", 11, DIM)
            y += 14
        y += 12
        if f.outcome_division is None:
            put_text(img, (x, y), "Negotiation: none yet", 12, TEXT)
            return
        put_text(img, (x, y), f"Last negotiation (division {f.outcome_division})", 12, TEXT)
        y += 18
        for o in f.outcomes:
            put_text(img, (x + 8, y), o.text(), 11, CRASH if o.fallback else TEXT)
            y += 14


def _wrap(text: str, width: int) -> list[str]:
    lines, line = [], ""
    for word in text.split(" "):
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}" if line else word
    return lines + [line] if line else lines


def write_video(images, path: str | Path, fps: float) -> int:
    """Writes the frames (palette images of one size) as a GIF or an MP4 (``ffmpeg``);
    returns their number. :class:`VideoError` for an output :func:`check_output`
    refuses or an encoder that fails."""
    ext = check_output(path)
    if ext == ".gif":
        images = list(images)
        if not images:
            raise VideoError("no frames to write")
        images[0].save(path, save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0, optimize=False)
        return len(images)
    return _write_mp4(images, Path(path), fps)


def _write_mp4(images, path: Path, fps: float) -> int:
    n, proc = 0, None
    try:
        for img in images:
            if proc is None:
                w, h = img.size
                proc = subprocess.Popen(
                    ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
                     "-s", f"{w}x{h}", "-r", f"{fps}", "-i", "-", "-pix_fmt", "yuv420p",
                     "-vcodec", "libx264", str(path)],
                    stdin=subprocess.PIPE, stderr=subprocess.PIPE)
            try:
                proc.stdin.write(img.convert("RGB").tobytes())
            except BrokenPipeError:  # it stopped reading: its status and stderr say why
                break
            n += 1
    finally:
        if proc is not None:
            try:
                proc.stdin.close()
            except BrokenPipeError:
                pass
            err = proc.stderr.read().decode(errors="replace").strip()
            if proc.wait() != 0:
                raise VideoError(f"ffmpeg failed: {err.splitlines()[-1] if err else proc.returncode}")
    if n == 0:
        raise VideoError("no frames to write")
    return n


def render_timeline(timeline: Timeline, path: str | Path, every: int = 2, title: str = "",
                    dt: float = 0.1) -> int:
    """Renders every ``every``-th step of ``timeline`` (and its last) to ``path`` at real
    time (``dt`` simulated seconds per step); returns the number of frames."""
    check_output(path)
    if timeline.map is None:
        raise VideoError("no map (/v2x/map) to draw the frames on")
    if not timeline.states:
        raise VideoError("no vehicle states (/v2x/vehicle_states) to draw")
    renderer = Renderer(timeline.map, title)
    return write_video((renderer.draw(f) for f in timeline.frames(every)), path, fps=1 / (every * dt))
