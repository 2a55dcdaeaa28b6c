"""Exercise 05 (robustness and data): IoU of a mask, scoring a detection, a threshold search.

Expected values are computed here, in the grader, from :func:`q1course.learned.iou` and
:func:`q1course.learned.load_detector` on the inputs of ``cases/05_robustness_and_data.json``:
drawn rectangles, seeded random masks, and the course's test images with their exact ball masks.
"""

import functools

import cv2
import numpy as np

from q1course import images, learned, vision

from . import scenes
from .checks import close, number
from .tasks import Case, Task, describe, load_cases

LESSON = "05_robustness_and_data"
SCORES = ("hit", "miss", "false alarm", "correct rejection")


@functools.cache
def _data():
    return load_cases(LESSON)


def _rectangles(size, rects):
    mask = np.zeros(size, np.uint8)
    for y0, x0, y1, x1 in rects:
        mask[y0 : y1 + 1, x0 : x1 + 1] = 255
    return mask


def _iou_cases():
    pairs = [
        (s["label"], _rectangles(s["size"], s["a"]), _rectangles(s["size"], s["b"]))
        for s in _data()["iou_rectangles"]
    ]
    pairs += [
        (s["label"], scenes.random_mask(s), scenes.random_mask(s["truth"]))
        for s in _data()["iou_random"]
    ]
    for name in _data()["iou_assets"]:
        bgr = images.load(name)
        pairs.append(
            (
                f"article's mask of test image '{name}' against its true ball mask",
                vision.clean_mask(vision.hsv_mask(bgr)),
                images.load_mask(name),
            )
        )
    return [Case(label, (a, b), learned.iou(a, b)) for label, a, b in pairs]


def _check_iou(value, case):
    value = number(value)
    if value is None:
        return "returned something other than a finite number"
    if not 0 <= value <= 1:
        return f"returned {value:.4g}; an IoU lies in [0, 1]"
    if not close(value, case.expected, abs_tol=1e-6):
        return "differs from the intersection over union by more than 1e-6"
    return None


def _expected_score(target, truth, tolerance=8.0):
    if not truth.any():
        return "correct rejection" if target is None else "false alarm"
    if target is None:
        return "miss"
    ys, xs = np.nonzero(truth)
    return "hit" if np.hypot(target[0] - xs.mean(), target[1] - ys.mean()) <= tolerance else "miss"


def _score_cases():
    cases = []
    for s in _data()["score"]:
        truth = np.zeros(s["size"], np.uint8)
        if s["disc"] is not None:
            cv2.circle(truth, tuple(s["disc"][:2]), s["disc"][2], 255, -1)
        target = None if s["target"] is None else tuple(s["target"])
        cases.append(Case(s["label"], (target, truth), _expected_score(target, truth)))
    return cases


def _check_score(value, case):
    if value not in SCORES:
        return (
            f"returned {describe(value)}; one of {', '.join(repr(s) for s in SCORES)} was expected"
        )
    if value != case.expected:
        return f"returned {value!r}, which is not this frame's verdict"
    return None


def _probability(bgr):
    """The shipped learned detector's ball probability, upsampled to the image's size."""
    small = learned.load_detector().probability(bgr)
    return cv2.resize(small, bgr.shape[1::-1], interpolation=cv2.INTER_LINEAR)


def _square_maps():
    """(label, probability, truth) of drawn maps: a true square, a halo, constant levels."""
    for s in _data()["threshold_squares"]:
        probability = np.full(s["size"], s["outside"], np.float32)
        if "halo" in s:
            y0, x0, y1, x1 = s["halo"]
            probability[y0 : y1 + 1, x0 : x1 + 1] = s["halo_value"]
        y0, x0, y1, x1 = s["square"]
        probability[y0 : y1 + 1, x0 : x1 + 1] = s["inside"]
        yield s["label"], probability, _rectangles(s["size"], [s["square"]])


def _threshold_cases():
    spec = _data()["threshold"]
    maps = list(_square_maps())
    maps += [
        (
            f"learned probability of test image '{name}'",
            _probability(images.load(name)),
            images.load_mask(name),
        )
        for name in spec["assets"]
    ]
    cases = []
    for label, probability, truth in maps:
        scores = [
            learned.iou((probability > t).astype(np.uint8) * 255, truth) for t in spec["candidates"]
        ]
        best = spec["candidates"][int(np.argmax(scores))]  # the first of equals, like max()
        cases.append(Case(label, (probability, truth, list(spec["candidates"])), best))
    return cases


def _check_threshold(value, case):
    if isinstance(value, bool) or number(value) is None:
        return f"returned {describe(value)}; one of the candidate thresholds was expected"
    if number(value) not in case.args[2]:
        return "returned a value that is not one of the candidates"
    if number(value) != case.expected:
        return "is not the candidate with the highest IoU (the first of equals)"
    return None


# q1course's own IoU, and the two functions that count the same pixels another way.
_REFERENCE = (
    "q1course.learned.iou",
    "q1course.learned.evaluate",
    "q1course.metrics.mask_scores",
    "q1course.viz.mask_overlay",
)

TASKS = (
    Task("05.iou", "iou", 3, _iou_cases, _check_iou, forbidden=_REFERENCE),
    Task("05.score_frame", "score_frame", 3, _score_cases, _check_score, forbidden=_REFERENCE),
    Task(
        "05.best_threshold",
        "best_threshold",
        4,
        _threshold_cases,
        _check_threshold,
        forbidden=_REFERENCE,
    ),
)
