"""Exercise 01 (HSV segmentation): OpenCV's HSV by hand, the red mask, mask cleaning."""

import functools

import cv2
import numpy as np

from q1course import vision

from . import scenes
from .checks import close, mask_problem, number
from .tasks import Case, Task, describe, load_cases

LESSON = "01_hsv_segmentation"


@functools.cache
def _data():
    return load_cases(LESSON)


def _hsv_cases():
    cases = []
    for bgr in _data()["bgr_to_hsv"]:
        expected = cv2.cvtColor(np.array([[bgr]], np.uint8), cv2.COLOR_BGR2HSV)[0, 0].tolist()
        cases.append(Case(f"pixel {len(cases) + 1}", tuple(int(v) for v in bgr), expected))
    return cases


def _check_hsv(value, case):
    if not isinstance(value, list) or len(value) != 3:
        return f"returned {describe(value)}; a tuple (h, s, v) was expected"
    numbers = [number(v) for v in value]
    if any(n is None for n in numbers):
        return "(h, s, v) must be three finite numbers"
    if not all(isinstance(v, int) for v in value):  # numpy integers arrive as int; no bools here
        return "(h, s, v) must be ints, like OpenCV's 8-bit HSV (round them)"
    h, s, v = numbers
    eh, es, ev = case.expected
    # OpenCV's 8-bit conversion uses fixed-point tables: allow its rounding (one level), and
    # measure hue around the circle, where 179 and 0 are neighbours.
    if not (0 <= h < 180):
        return f"hue {h:g} is outside OpenCV's 0..179 (a halved angle of 180 is 0)"
    hue_gap = min(abs(h - eh), 180 - abs(h - eh))
    if not (close(hue_gap, 0, abs_tol=1) and close(s, es, abs_tol=1) and close(v, ev, abs_tol=1)):
        return "differs from OpenCV's HSV by more than one level"
    return None


def _mask_cases():
    cases = []
    for spec in _data()["scenes"]:
        image = scenes.draw(spec)
        cases.append(Case(spec["label"], (image,), vision.hsv_mask(image)))
    return cases


def _clean_cases():
    cases = []
    for spec in _data()["scenes"]:
        if "specks" in spec or "noise" in spec:
            mask = vision.hsv_mask(scenes.draw(spec))
            cases.append(Case(spec["label"] + " (its red mask)", (mask,), vision.clean_mask(mask)))
    for spec in _data()["random_masks"]:
        mask = scenes.random_mask(spec)
        cases.append(Case(spec["label"], (mask,), vision.clean_mask(mask)))
    return cases


def _check_mask(value, case):
    return mask_problem(value, case.expected)


TASKS = (
    Task(
        "01.bgr_to_hsv",
        "bgr_to_hsv",
        2,
        _hsv_cases,
        _check_hsv,
        forbidden=(
            "cv2.cvtColor",
            "colorsys.rgb_to_hsv",
            "matplotlib.colors.rgb_to_hsv",
            "q1course.vision.hsv_mask",
        ),
    ),
    Task(
        "01.red_mask",
        "red_mask",
        3,
        _mask_cases,
        _check_mask,
        forbidden=("q1course.vision.hsv_mask", "q1course.vision.find_target"),
    ),
    Task(
        "01.clean",
        "clean",
        2,
        _clean_cases,
        _check_mask,
        forbidden=("q1course.vision.clean_mask", "q1course.vision.find_target"),
    ),
)
