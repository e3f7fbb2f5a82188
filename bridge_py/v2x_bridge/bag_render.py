"""``v2x-render BAG --out FILE.gif|.mp4``: the episode video from a recorded bag.

The bag feed of the renderer (``render.py``): the messages of ``timeline.TOPICS`` are
decoded with ``mcap-ros2-support`` from the bag's own schemas (no ROS, no v2x_msgs
build needed) and drawn exactly as the bridge draws its live ``--gif``. ``v2x bag
render`` runs this. Bad input (no such bag, no .mcap in it, an unreadable file, an
output that is neither .gif nor .mp4, .mp4 without ffmpeg) prints one line and exits 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .render import VideoError, check_output, render_timeline
from .timeline import TOPICS, Timeline

EXIT_USAGE = 2


class BagError(Exception):
    """A bag that cannot be read."""


def mcap_file(bag: Path) -> Path:
    """The MCAP file of a bag directory (or the file itself)."""
    if bag.is_file():
        return bag
    if not bag.is_dir():
        raise BagError(f"no such bag: {str(bag)!r}")
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"{str(bag)!r} is not a bag: no .mcap file in it")
    return files[0]


def read_timeline(bag: Path) -> Timeline:
    """The video's messages of ``bag``, in log-time order."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = mcap_file(bag)
    timeline = Timeline()
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, decoded in reader.iter_decoded_messages(
                    topics=list(TOPICS), log_time_order=True):
                timeline.add(channel.topic, decoded)
    except (McapError, OSError, ValueError, EOFError) as e:
        raise BagError(f"cannot read {str(path)!r}: {e} (`v2x bag recover` repairs a cut-off bag)") from e
    return timeline


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="v2x-render", description=__doc__.split("\n\n")[0])
    p.add_argument("bag", type=Path, help="the bag directory (or its .mcap file)")
    p.add_argument("--out", required=True, type=Path, help="the video: FILE.gif or FILE.mp4")
    p.add_argument("--every", type=int, default=2, help="draw every N-th step (and the last)")
    p.add_argument("--title", default=None, help="title on the frames (default: the bag's name)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(argv)
    except SystemExit as e:  # argparse printed its usage line
        return EXIT_USAGE if e.code else 0
    try:
        if args.every < 1:
            raise VideoError(f"--every must be >= 1, got {args.every}")
        check_output(args.out)
        t0 = time.monotonic()
        timeline = read_timeline(args.bag)
        title = args.title if args.title is not None else args.bag.resolve().name.removesuffix(".mcap")
        n = render_timeline(timeline, args.out, every=args.every, title=title)
    except (BagError, VideoError) as e:
        print(f"v2x-render: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(f"{args.out}: {n} frames from {len(timeline.states)} steps in {time.monotonic() - t0:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
