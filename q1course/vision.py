"""Pixels to target: the article's ``color_detector`` node without ROS.

BGR image -> HSV -> ``inRange`` over two red ranges -> open, then close (5x5) -> largest external
contour -> centroid from its image moments. What it hands on is a :class:`Target` (the article
publishes it as a ``PointStamped`` on ``/target_position``), or ``None`` when nothing red is seen.
"""

from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np

from q1course import _checks


class HSVRange(NamedTuple):
    """An inclusive OpenCV HSV box: hue 0..179, saturation and value 0..255."""

    lower: tuple
    upper: tuple


RED = (HSVRange((0, 100, 100), (10, 255, 255)), HSVRange((160, 100, 100), (179, 255, 255)))
"""The article's red: OpenCV hue wraps at 180, so red needs a range at each end."""


@dataclass(frozen=True)
class Target:
    """Where the detector sees the target in the image.

    Attributes
    ----------
    x, y : float
        Centroid of the blob in pixels (column, row; origin top-left).
    area : float
        Area of the blob's contour in pixels.
    stamp : float or None
        When the image was captured (seconds, any clock), copied from the image, not the time of
        processing: the article's ``PointStamped`` header should carry ``msg.header.stamp``.
        ``None`` when the image had no stamp (``find_target`` is given a bare array). Like a
        message header, it is left out of the repr and of ``==`` (same detection, any time).
    """

    x: float
    y: float
    area: float
    stamp: float = field(default=None, repr=False, compare=False)


def _check_ranges(ranges):
    if ranges is RED:  # the default, already valid: skip the per-frame re-checking
        return RED
    return tuple(HSVRange(*box) for box in _checks.hsv_ranges("ranges", ranges))


def _check_kernel_size(kernel_size):
    kernel_size = _checks.integer("kernel_size", kernel_size, minimum=1)
    if kernel_size % 2 == 0:
        raise ValueError(f"kernel_size must be an odd positive int (e.g. 5), got {kernel_size}")
    return kernel_size


def hsv_mask(bgr, ranges=RED):
    """Pixels whose HSV colour lies in any of ``ranges``.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
        Image in OpenCV's BGR channel order.
    ranges : sequence of (lower, upper)
        Inclusive HSV boxes in OpenCV units (hue 0..179); default :data:`RED`.

    Returns
    -------
    ndarray, (H, W) uint8
        255 where the colour matches, 0 elsewhere.
    """
    return _hsv_mask(_checks.bgr_image("bgr", bgr), _check_ranges(ranges))


def _hsv_mask(bgr, boxes):
    # The article's mask: one inRange per box, OR-ed. Not "+": two 255s would wrap to 254 in
    # uint8 wherever boxes overlap. q1course.fast shows quicker ways to the same pixels.
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    mask = None
    for lower, upper in boxes:
        box_mask = cv2.inRange(hsv, np.array(lower, np.uint8), np.array(upper, np.uint8))
        mask = box_mask if mask is None else cv2.bitwise_or(mask, box_mask)
    return mask


def clean_mask(mask, kernel_size=5):
    """Remove specks (open) and fill small holes and gaps (close) with a square kernel of ones.

    Parameters
    ----------
    mask : ndarray, (H, W) uint8 or bool
        Binary mask, 0 or 255 (any non-zero counts as set).
    kernel_size : int
        Side of the square kernel in pixels, odd; the article uses 5. Blobs narrower than this
        vanish (open); holes and gaps narrower than this are filled (close).

    Returns
    -------
    ndarray, (H, W) uint8 of 0/255
    """
    # Any non-zero pixel is set: make it 255 first, so a 0/1 mask comes back 0/255 too.
    binary = cv2.compare(_checks.mask("mask", mask), 0, cv2.CMP_NE)
    return _clean_mask(binary, _check_kernel_size(kernel_size))


def _clean_mask(mask, kernel_size):
    kernel = np.ones((kernel_size, kernel_size), np.uint8)
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(opened, cv2.MORPH_CLOSE, kernel)


def largest_blob(mask, min_area=0.0):
    """The external contour of largest area in ``mask``, or ``None``.

    Parameters
    ----------
    mask : ndarray, (H, W) uint8 or bool
    min_area : float
        Contours with an area below this (pixels) are ignored.

    Returns
    -------
    ndarray (N, 1, 2) int32 or None
        The contour's points (column, row) in pixels, as OpenCV returns them.
    """
    return _largest_blob(
        _checks.mask("mask", mask), _checks.real_number("min_area", min_area, minimum=0)
    )[0]


def _largest_blob(mask, min_area):
    """The largest external contour and its area, or ``(None, 0.0)``."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None, 0.0
    areas = [cv2.contourArea(contour) for contour in contours]
    best = max(range(len(contours)), key=areas.__getitem__)  # the first of equals, like max()
    if areas[best] < min_area:
        return None, 0.0
    return contours[best], areas[best]


def centroid(contour):
    """Centroid ``(x, y)`` in pixels of a contour from its image moments; ``None`` if m00 == 0."""
    if not isinstance(contour, np.ndarray):
        raise TypeError(
            f"contour must be a numpy array of points as cv2.findContours returns, "
            f"got {type(contour).__name__}"
        )
    moments = cv2.moments(contour)
    if moments["m00"] == 0:
        return None
    return moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]


def find_target(bgr, ranges=RED, kernel_size=5, min_area=0.0):
    """Find the largest blob of the target colour: the article's detector.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
        Camera image in BGR order (any crop or view works).
    ranges : sequence of (lower, upper)
        HSV boxes of the target colour; default the article's :data:`RED`.
    kernel_size : int
        Side of the open/close kernel in pixels (odd).
    min_area : float
        Blobs with a smaller contour area (pixels) count as no target.

    Returns
    -------
    Target or None
        Centroid (pixels) and area (pixels) of the largest blob, ``None`` when nothing is found.
    """
    min_area = _checks.real_number("min_area", min_area, minimum=0)
    kernel_size = _check_kernel_size(kernel_size)
    mask = _clean_mask(_hsv_mask(_checks.bgr_image("bgr", bgr), _check_ranges(ranges)), kernel_size)
    contour, area = _largest_blob(mask, min_area)
    if contour is None:
        return None
    center = centroid(contour)
    if center is None:  # a blob of zero area (a line): the article publishes nothing either
        return None
    return Target(x=float(center[0]), y=float(center[1]), area=float(area))


def draw_target(bgr, target):
    """An annotated copy of ``bgr``: a green dot and "Target: (cx, cy)", like the article's window.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
        The camera image (BGR); it is not modified.
    target : Target or None
        What :func:`find_target` returned (anything with ``x`` and ``y`` in pixels works);
        ``None`` writes "no target" instead.

    Returns
    -------
    ndarray, (H, W, 3) uint8
        The annotated copy.
    """
    canvas = _checks.bgr_image("bgr", bgr).copy()
    if target is not None and not (hasattr(target, "x") and hasattr(target, "y")):
        raise TypeError(
            f"target must be a Target (with x, y in pixels) or None, got {type(target).__name__}"
        )
    scale = max(canvas.shape[1] / 640, 0.4)
    if target is None:
        cv2.putText(
            canvas,
            "no target",
            (10, int(30 * scale)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.7 * scale,
            (0, 0, 255),
            max(1, round(2 * scale)),
        )
        return canvas
    cx, cy = int(target.x), int(target.y)
    cv2.circle(canvas, (cx, cy), max(2, round(5 * scale)), (0, 255, 0), -1)
    cv2.putText(
        canvas,
        f"Target: ({cx}, {cy})",
        (cx + 10, max(cy - 10, 15)),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.6 * scale,
        (0, 255, 0),
        max(1, round(2 * scale)),
    )
    return canvas
