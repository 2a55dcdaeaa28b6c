"""Self-checks of exercise 06 (ROI tracker), on public frames that differ from the grader's.

Each ``check_<task>(function)`` prints what it gave, what came back and what was expected of it,
then a verdict; it never raises (see :mod:`q1course.grading.selfcheck`).
"""

import numpy as np

from .selfcheck import _run


def _frame(circles, size=(120, 160)):
    import cv2

    image = np.full((*size, 3), (90, 140, 60), np.uint8)
    for cx, cy, r in circles:
        cv2.circle(image, (cx, cy), r, (30, 30, 220), -1)
    return image


def _is_window(value):
    return (
        isinstance(value, tuple)
        and len(value) == 4
        and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in value)
    )


def check_search_window(search_window):
    """Self-check for ``search_window(x, y, area, width, height, grow, margin) -> (x0, y0, x1, y1)``."""
    _run(
        "search_window around a ball of radius 10 in the middle",
        "x=80.5, y=60.5, area=314.16 (r = 10 px), 160x120 image, grow 2, margin 5",
        search_window,
        (80.5, 60.5, 314.16, 160, 120, 2.0, 5),
        [
            ("a tuple of 4 ints", _is_window),
            (
                "half-width 2*10 + 5 = 25, ends exclusive: (55, 35, 106, 86)",
                lambda v: tuple(v) == (55, 35, 106, 86),
            ),
        ],
    )
    _run(
        "search_window near the top-left corner",
        "x=5, y=3, area=314.16, 160x120 image, grow 2, margin 5",
        search_window,
        (5.0, 3.0, 314.16, 160, 120, 2.0, 5),
        [
            ("clipped to the image: starts at (0, 0)", lambda v: tuple(v[:2]) == (0, 0)),
            ("ends at (31, 29)", lambda v: tuple(v[2:]) == (31, 29)),
        ],
    )


def check_find_in_window(find_in_window):
    """Self-check for ``find_in_window(bgr, window) -> Target | None`` in full-image pixels."""
    image = _frame([(100, 70, 10)])
    _run(
        "find_in_window with the ball well inside",
        "160x120 image, red disc r=10 at (100, 70), window (70, 40, 131, 101)",
        find_in_window,
        (image, (70, 40, 131, 101)),
        [
            (
                "a Target near (100, 70) in full-image pixels",
                lambda t: abs(t.x - 100) <= 1 and abs(t.y - 70) <= 1,
            ),
        ],
    )
    _run(
        "find_in_window with the window cutting through the ball",
        "same image, window (95, 40, 156, 101)",
        find_in_window,
        (image, (95, 40, 156, 101)),
        [
            ("None: red touches the window's inner edge", lambda t: t is None),
        ],
    )
    _run(
        "find_in_window on an empty window",
        "same image, window (0, 0, 40, 40)",
        find_in_window,
        (image, (0, 0, 40, 40)),
        [("None", lambda t: t is None)],
    )


def check_track(track):
    """Self-check for ``track(frames) -> (targets, full_searches)``."""
    frames = np.stack([_frame([(40 + 3 * k, 60, 10)]) for k in range(8)])
    _run(
        "track on a ball moving 3 px a frame",
        "8 frames 160x120, red disc r=10 from (40, 60) to (61, 60)",
        track,
        (frames,),
        [
            ("(targets, full_searches) with 8 targets", lambda v: len(v) == 2 and len(v[0]) == 8),
            (
                "every target within 1 px of the ball",
                lambda v: all(
                    abs(t.x - (40 + 3 * k)) <= 1 and abs(t.y - 60) <= 1 for k, t in enumerate(v[0])
                ),
            ),
            ("1 full-frame search (the first frame), the rest in the window", lambda v: v[1] == 1),
        ],
    )
    lost = np.stack([_frame([(40, 60, 10)]), _frame([]), _frame([(45, 60, 10)])])
    _run(
        "track when the ball vanishes for a frame",
        "3 frames: ball, nothing, ball",
        track,
        (lost,),
        [
            ("None on the empty frame", lambda v: v[0][1] is None and v[0][0] is not None),
            ("3 full-frame searches (nothing to track after a lost frame)", lambda v: v[1] == 3),
        ],
    )
