"""Exercise 06 (ROI tracker): the search window, the window search, and the tracker on episodes.

The tracker is judged on frames of hidden closed-loop episodes (rendered in the grader's process
with the article's detector driving) and on drawn sequences: its answer on every frame must be
the reference tracker's (:class:`q1course.fast.Tracker`, which is the article's detector except
where a bigger blob lies outside the window), and it must not search the full frame more often
than a tracker needs to.
"""

import functools

import cv2
import numpy as np

from q1course import fast, images, latency, sim, vision

from .checks import close, number
from .tasks import Case, Task, describe, load_cases

LESSON = "06_roi_tracker"
_FORBIDDEN = ("q1course.fast.Tracker", "q1course.fast._window", "q1course.fast._window_target")


@functools.cache
def _data():
    return load_cases(LESSON)


def _window_cases():
    cases = []
    for x, y, area, width, height, grow, margin in _data()["windows"]:
        last = vision.Target(x, y, area)
        cases.append(
            Case(
                f"last target ({x}, {y}), area {area} px, in a {width}x{height} image, "
                f"grow {grow}, margin {margin}",
                (x, y, area, width, height, grow, margin),
                fast._window(last, width, height, grow, margin),
            )
        )
    return cases


def _check_window(value, case):
    if (
        not isinstance(value, list)
        or len(value) != 4
        or any(isinstance(v, bool) or not isinstance(v, int) for v in value)
    ):
        return f"returned {describe(value)}; a tuple (x0, y0, x1, y1) of 4 ints was expected"
    if tuple(value) != tuple(case.expected):
        return "window differs (check the half-width, int() of each bound, +1 on the end, and clipping)"
    return None


def _search_cases():
    boxes = vision._check_ranges(vision.RED)
    cases = []
    for spec in _data()["window_searches"]:
        image, window = images.load(spec["image"]), tuple(spec["window"])
        expected = fast._window_target(image, window, boxes, fast.hue_gap(), 5, 0.0)
        cases.append(
            Case(f"test image '{spec['image']}', window {window}", (image, window), expected)
        )
    return cases


def _as_point(value):
    """``(x, y)`` of a returned Target (plain data), or None if it is not one."""
    fields = value.get("fields") if isinstance(value, dict) and "__object__" in value else None
    if not fields or not {"x", "y"} <= set(fields):
        return None
    x, y = number(fields["x"]), number(fields["y"])
    return None if x is None or y is None else (x, y)


def _check_search(value, case):
    expected = case.expected
    if expected is None:
        return (
            None
            if value is None
            else (
                f"returned {describe(value)}; None was expected (no blob, or red touching an inner edge)"
            )
        )
    if value is None:
        return "returned None, but the window holds the ball clear of its inner edges"
    point = _as_point(value)
    if point is None:
        return f"returned {describe(value)}; a vision.Target in full-image pixels was expected"
    if not (close(point[0], expected.x, abs_tol=1.0) and close(point[1], expected.y, abs_tol=1.0)):
        return "centroid off by more than 1 px (is it in full-image pixels, window corner added?)"
    return None


def _sequence_frames(spec):
    height, width = spec["size"]
    frames = []
    for circles in spec["frames"]:
        image = np.full((height, width, 3), spec["background"], np.uint8)
        for cx, cy, r in circles:
            cv2.circle(image, (cx, cy), r, (30, 30, 220), -1)
        frames.append(image)
    return np.stack(frames)


def _tracked(frames):
    """What a tracker must return per frame, and the fewest and most full-frame searches allowed."""
    reference = fast.Tracker()
    targets = [reference.find_target(frame) for frame in frames]
    points = [None if t is None else (t.x, t.y) for t in targets]
    # Without a previous target there is nothing to track: the full frame is the only way.
    needed = 1 + sum(t is None for t in targets[:-1])
    most = max(reference.full_searches, needed) + max(2, len(frames) // 10)
    return points, needed, most


def _track_cases():
    settings = _data()["episodes"]
    cases = []
    for scenario, seed in settings["runs"]:
        with sim.World(
            seed=seed, scenario=scenario, width=settings["width"], height=settings["height"]
        ) as world:
            frames, _ = latency.record_frames(world, duration=settings["duration"])
        cases.append(
            Case(
                f"{scenario} episode, seed {seed}, {len(frames)} frames",
                (frames,),
                _tracked(frames),
            )
        )
    for spec in _data()["sequences"]:
        frames = _sequence_frames(spec)
        cases.append(Case(f"{spec['label']} ({len(frames)} frames)", (frames,), _tracked(frames)))
    return cases


def _check_track(value, case):
    points, needed, most = case.expected
    if not isinstance(value, list) or len(value) != 2 or not isinstance(value[0], list):
        return f"returned {describe(value)}; (targets, full_searches) was expected"
    targets, full = value
    if len(targets) != len(points):
        return f"returned {len(targets)} targets for {len(points)} frames"
    for k, (got, expected) in enumerate(zip(targets, points)):
        if expected is None:
            if got is not None:
                return f"frame {k}: returned a target where the tracker should see none"
            continue
        if got is None:
            return f"frame {k}: returned None, but the tracked ball is in view"
        point = _as_point(got)
        if point is None:
            return f"frame {k}: returned {describe(got)}; a vision.Target was expected"
        if not (
            close(point[0], expected[0], abs_tol=1.0) and close(point[1], expected[1], abs_tol=1.0)
        ):
            return f"frame {k}: centroid off by more than 1 px from the tracked ball's"
    full = number(full)
    if full is None or full != int(full):
        return "full_searches must be a whole number"
    if full < needed:
        return (
            f"counted {int(full)} full-frame searches, but {needed} frames have no previous "
            "target: count every search of the whole frame"
        )
    if full > most:
        return (
            f"searched the full frame {int(full)} times in {len(points)} frames: more than a "
            "tracker needs here (search the window first, fall back only when it cannot answer)"
        )
    return None


TASKS = (
    Task(
        "06.search_window", "search_window", 2, _window_cases, _check_window, forbidden=_FORBIDDEN
    ),
    Task(
        "06.find_in_window", "find_in_window", 3, _search_cases, _check_search, forbidden=_FORBIDDEN
    ),
    Task(
        "06.track", "track", 5, _track_cases, _check_track, forbidden=_FORBIDDEN, call_timeout=30.0
    ),
)
