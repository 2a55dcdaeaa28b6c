"""What do episode bags cost, and how fast does detect-bag read them?

Prints, from one run (figures are only compared within a run, never asserted):

1. One episode at 640x480 (the article's camera) written as an MCAP bag with raw bgr8 images and
   with JPEG images: size per frame and per simulated second, and the episode's wall time with
   and without writing the bags (what recording costs the loop).
2. ``detect_bag`` over each bag: images per second, beside the article's detector alone on the
   same frames (the difference is reading, decoding and writing).
3. The same frames in a sqlite3 bag (Humble's default storage): size and detect-bag speed.

Run: ``.venv/bin/python benchmarks/bench_rosbag.py`` (add ``--quick`` for a shorter episode).
"""

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import article

from q1course import bag_detections, loop, rosbag, sim


def _size_mb(folder):
    return sum(f.stat().st_size for f in folder.iterdir()) / 1e6


def _episode(seconds, bags=()):
    with sim.World(seed=3) as world:
        writers = [rosbag.EpisodeBag(path, world, **options) for path, options in bags]

        def on_frame(*frame):
            for writer in writers:
                writer.on_frame(*frame)

        start = time.perf_counter()
        episode = loop.follow(world, duration=seconds, on_frame=on_frame if writers else None)
        for writer in writers:
            with writer:
                writer.finish(episode)
        return episode, time.perf_counter() - start


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 2 s episode instead of 6 s")
    args = parser.parse_args(argv)
    seconds = 2.0 if args.quick else 6.0
    work = Path(tempfile.mkdtemp(prefix="bench_rosbag_"))
    try:
        bags = {
            "raw bgr8": (work / "raw", {}),
            "jpeg": (work / "jpeg", {"compressed": True}),
            "sqlite3 raw": (work / "sqlite", {"storage": "sqlite3"}),
        }
        _, bare = _episode(seconds)
        episode, recorded = _episode(seconds, bags.values())
        frames = episode.frames
        print(f"episode: {frames} frames at 640x480 ({seconds:g} simulated s)")
        print(
            f"  loop alone {bare:.2f} s wall, writing the three bags {recorded:.2f} s "
            f"({recorded / bare:.1f}x)"
        )
        images = [image for _, _, image in rosbag.read_images(work / "raw")]
        start = time.perf_counter()
        for image in images:
            article.detector(image)
        alone = frames / (time.perf_counter() - start)
        print(f"article's detector alone: {alone:.0f} images/s")
        for name, (path, _) in bags.items():
            result = bag_detections.detect_bag(path)
            size = _size_mb(path)
            print(
                f"{name:12s} bag {size:7.1f} MB ({1000 * size / frames:6.1f} kB/frame, "
                f"{size / seconds:5.1f} MB per simulated s); detect-bag "
                f"{result.frames / result.seconds:5.0f} images/s "
                f"({result.frames / result.seconds / alone:.2f}x the detector alone), "
                f"found {result.found}/{result.frames}"
            )
    finally:
        shutil.rmtree(work)


if __name__ == "__main__":
    main()
