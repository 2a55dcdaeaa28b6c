"""Exercise 02 (centroid): moments by hand, the largest blob's centroid, the detector, bearing."""

import functools

import cv2
import numpy as np

from q1course import camera, images, vision

from . import scenes
from .checks import close, number, point_problem
from .tasks import Case, Task, describe, load_cases

LESSON = "02_centroid"


@functools.cache
def _data():
    return load_cases(LESSON)


def _masks():
    """(label, mask) pairs: drawn rectangles, seeded random blobs, and masks of the test images."""
    found = []
    for spec in _data()["rectangles"]:
        mask = np.zeros(spec["size"], np.uint8)
        for x0, y0, x1, y1 in spec["rects"]:
            mask[y0 : y1 + 1, x0 : x1 + 1] = 255
        found.append((spec["label"], mask))
    found += [(spec["label"], scenes.random_mask(spec)) for spec in _data()["random_masks"]]
    for name in _data()["asset_masks"]:
        found.append(
            (
                f"red mask of test image '{name}'",
                vision.clean_mask(vision.hsv_mask(images.load(name))),
            )
        )
    return found


def _moments_cases():
    cases = []
    for label, mask in _masks():
        m = cv2.moments(mask, binaryImage=True)
        expected = None if m["m00"] == 0 else (m["m10"] / m["m00"], m["m01"] / m["m00"])
        cases.append(Case(label, (mask,), expected))
    return cases


def _blob_cases():
    cases = []
    for label, mask in _masks():
        contour = vision.largest_blob(mask)
        cases.append(Case(label, (mask,), None if contour is None else vision.centroid(contour)))
    return cases


def _images():
    found = [(spec["label"], scenes.draw(spec)) for spec in _data()["scenes"]]
    width, height = _data()["asset_scale"]
    for name in _data()["asset_images"]:
        small = cv2.resize(images.load(name), (width, height), interpolation=cv2.INTER_AREA)
        found.append((f"test image '{name}' at {width}x{height}", small))
    return found


def _detect_cases():
    return [Case(label, (image,), vision.find_target(image)) for label, image in _images()]


def _check_detect(value, case):
    expected = case.expected
    if expected is None:
        return (
            None
            if value is None
            else f"returned {describe(value)}; None was expected (no red blob)"
        )
    if value is None:
        return "returned None, but there is a red blob"
    fields = value.get("fields") if isinstance(value, dict) and "__object__" in value else None
    if not fields or not {"x", "y", "area"} <= set(fields):
        return f"returned {describe(value)}; a vision.Target(x, y, area) was expected"
    point = point_problem([fields["x"], fields["y"]], (expected.x, expected.y), 1.0)
    if point:
        return f"centroid {point}"
    area = number(fields["area"])
    if area is None or not close(area, expected.area, abs_tol=0.01 * expected.area + 1):
        return "area differs from the blob's contour area by more than 1 %"
    return None


def _bearing_cases():
    cases = []
    for x, width, height, fovy in _data()["bearings"]:
        lens = camera.Intrinsics.from_fovy(fovy, width, height)
        cases.append(
            Case(
                f"x={x} on a {width}x{height} camera, fovy {fovy} deg",
                (x, width, height, fovy),
                camera.bearing(x, lens),
            )
        )
    return cases


def _check_bearing(value, case):
    angle = number(value)
    if angle is None:
        return f"returned {describe(value)}; a finite angle in radians (float) was expected"
    if not close(angle, case.expected, abs_tol=1e-6):
        sign = (
            " (check the sign: left of centre is positive)"
            if close(-angle, case.expected, abs_tol=1e-6)
            else ""
        )
        return f"angle is off by more than 1e-6 rad{sign}"
    return None


TASKS = (
    Task(
        "02.moments_centroid",
        "moments_centroid",
        2,
        _moments_cases,
        lambda value, case: point_problem(value, case.expected, 1e-6),
        forbidden=(
            "cv2.moments",
            "q1course.vision.centroid",
            "q1course.vision.find_target",
            "scipy.ndimage.center_of_mass",
            "q1course.data.Frame",  # its ball_centroid is a mask's centroid
        ),
    ),
    Task(
        "02.largest_blob_centroid",
        "largest_blob_centroid",
        3,
        _blob_cases,
        lambda value, case: point_problem(value, case.expected, 1.0, "(cx, cy)"),
        forbidden=(
            "q1course.vision.largest_blob",
            "q1course.vision.centroid",
            "q1course.vision.find_target",
        ),
    ),
    Task(
        "02.detect",
        "detect",
        3,
        _detect_cases,
        _check_detect,
        forbidden=(
            "q1course.vision.find_target",
            "q1course.vision.largest_blob",
            "q1course.vision.centroid",
        ),
    ),
    Task(
        "02.pixel_to_bearing",
        "pixel_to_bearing",
        2,
        _bearing_cases,
        _check_bearing,
        forbidden=(
            "q1course.camera.bearing",
            "q1course.camera.pixel_of_bearing",
            "q1course.camera.Intrinsics",
        ),
    ),
)
