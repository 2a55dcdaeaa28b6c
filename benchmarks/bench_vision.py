"""How fast is the course's detector, and what does a camera frame cost?

Prints, from one run (figures are only ever compared within a run, never asserted):

1. ``vision.find_target`` at 640x480 next to the article's ``color_detector`` written plainly with
   the same OpenCV calls, as median milliseconds per frame and their ratio (must be <= 1.0:
   checking inputs may not cost more than the work). Calls alternate between the two, and which
   goes first, so that machine load and cache warmth hit both alike. Then where the difference
   comes from: the colour mask alone, and the input checks.
2. The robot camera's render time through ``sim.World`` at 640x480 and 320x240, with the ratio.

Run: ``.venv/bin/python benchmarks/bench_vision.py`` (add ``--quick`` for fewer repetitions).
"""

import argparse
import statistics
import sys
import time

import article
import cv2
import numpy as np

from q1course import ASSETS, _checks, fast, vision

article_detector = article.detector


def _images():
    """640x480 frames to time on: the rendered assets if present, else one synthetic frame."""
    folder = ASSETS / "images"
    frames = []
    for path in sorted(folder.glob("*.png")):
        if path.stem.endswith("_mask"):
            continue
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is not None and image.shape[:2] == (480, 640):
            frames.append((path.stem, image))
    if frames:
        return frames
    rng = np.random.default_rng(0)
    image = np.clip(rng.normal(110, 20, (480, 640, 3)), 0, 255).astype(np.uint8)
    cv2.circle(image, (400, 250), 60, (30, 30, 220), -1)
    return [("synthetic", image)]


def _median_ms(samples):
    return 1e3 * statistics.median(samples)


def bench_detector(repeats):
    frames = _images()
    ours, plain = [], []
    for _, image in frames:  # warm-up (first calls allocate and initialise OpenCV's kernels)
        vision.find_target(image)
        article_detector(image)
    for repeat in range(repeats):
        for _, image in frames:
            # Alternate which goes first: the second call finds the image already in the CPU's
            # cache, which is worth several percent at this size.
            pair = (
                (vision.find_target, article_detector)
                if repeat % 2
                else (article_detector, vision.find_target)
            )
            times = []
            for function in pair:
                start = time.perf_counter()
                function(image)
                times.append(time.perf_counter() - start)
            ours.append(times[pair.index(vision.find_target)])
            plain.append(times[pair.index(article_detector)])
    mismatches = []
    for name, image in frames:
        target, expected = vision.find_target(image), article_detector(image)
        got = None if target is None else (int(target.x), int(target.y))
        if got != expected:
            mismatches.append(name)
    # Where time can be cut: the colour mask (one 3-channel inRange for RED instead of two, see
    # q1course.fast.one_range_mask; vision keeps the article's two) and what checking inputs costs.
    hsv_plain, hsv_ours, checks = [], [], []
    boxes = vision._check_ranges(vision.RED)
    gap = fast.hue_gap(boxes)

    def plain_mask(image):
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        return cv2.bitwise_or(
            cv2.inRange(hsv, np.array([0, 100, 100]), np.array([10, 255, 255])),
            cv2.inRange(hsv, np.array([160, 100, 100]), np.array([179, 255, 255])),
        )

    def our_mask(image):
        return fast._one_range_mask(image, boxes, gap)

    for repeat in range(repeats):
        for _, image in frames:
            pair = (our_mask, plain_mask) if repeat % 2 else (plain_mask, our_mask)
            times = []
            for function in pair:
                start = time.perf_counter()
                function(image)
                times.append(time.perf_counter() - start)
            hsv_ours.append(times[pair.index(our_mask)])
            hsv_plain.append(times[pair.index(plain_mask)])
            start = time.perf_counter()
            _checks.bgr_image("bgr", image), vision._check_ranges(vision.RED)
            vision._check_kernel_size(5), _checks.real_number("min_area", 0.0, minimum=0)
            checks.append(time.perf_counter() - start)
    ours_ms, plain_ms = _median_ms(ours), _median_ms(plain)
    print(
        f"detector at 640x480, {len(frames)} frame(s) x {repeats} repeats, "
        f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} thread(s)"
    )
    print(f"  vision.find_target      median {ours_ms:7.3f} ms")
    print(f"  article's plain pipeline median {plain_ms:7.3f} ms")
    print(f"  ratio find_target / plain   {ours_ms / plain_ms:.3f}  (must be <= 1.0)")
    mask_ours, mask_plain = _median_ms(hsv_ours), _median_ms(hsv_plain)
    print(
        f"  colour mask alone: {mask_ours:.3f} ms (fast.one_range_mask: one inRange minus the "
        f"hue gap) vs "
        f"{mask_plain:.3f} ms (two inRange + OR), ratio {mask_ours / mask_plain:.3f}"
    )
    print(f"  input checks: {1e3 * _median_ms(checks):.1f} us per call")
    print(
        f"  same centroid as the article on {len(frames) - len(mismatches)}/{len(frames)} frames"
        + (f"; differs on {mismatches}" if mismatches else "")
    )
    return ours_ms / plain_ms


def bench_render(repeats):
    try:
        from q1course.sim import World
    except ImportError as error:
        print(f"render: skipped, q1course.sim is not available ({error})")
        return None
    figures = {}
    for width, height in ((640, 480), (320, 240)):
        with World(seed=0, width=width, height=height) as world:
            world.render()  # warm-up: the first frame compiles shaders and uploads textures
            samples = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                world.render()
                samples.append(time.perf_counter() - t0)
        figures[(width, height)] = _median_ms(samples)
    import os

    print(
        f"camera render via sim.World (MUJOCO_GL={os.environ.get('MUJOCO_GL')}), "
        f"{repeats} frames each"
    )
    for (width, height), ms in figures.items():
        print(f"  {width}x{height}  median {ms:7.2f} ms")
    print(
        f"  ratio 640x480 / 320x240     {figures[(640, 480)] / figures[(320, 240)]:.2f}"
        f"  (pixel ratio 4.00)"
    )
    return figures


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args(argv)
    ratio = bench_detector(60 if args.quick else 400)
    print(
        f"target find_target / plain <= 1.0: {'met' if ratio <= 1.0 else 'missed'} "
        "(figures, not a test)"
    )
    bench_render(10 if args.quick else 50)
    return 0


if __name__ == "__main__":
    sys.exit(main())
