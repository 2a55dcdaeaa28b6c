"""Pixels to target: the article's ``color_detector`` node without ROS.

BGR image -> HSV -> ``inRange`` over two red ranges -> open, then close (5x5) -> largest external
contour -> centroid from its image moments. What it hands on is a :class:`Target` (the article
publishes it as a ``PointStamped`` on ``/target_position``), or ``None`` when nothing red is seen.
"""

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np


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
    """

    x: float
    y: float
    area: float


def _check_bgr(image, name="bgr"):
    """Return ``image`` as an 8-bit, 3-channel, C-contiguous array or raise a clear error."""
    if not isinstance(image, np.ndarray):
        raise TypeError(f"{name} must be a numpy array (H, W, 3) of uint8, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise TypeError(f"{name} must have dtype uint8 (0..255 per channel), got {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3:
        hint = " (a grayscale image; colour detection needs BGR)" if image.ndim == 2 else ""
        raise ValueError(f"{name} must have shape (H, W, 3) in BGR order, got {image.shape}{hint}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"{name} is empty: shape {image.shape}")
    return np.ascontiguousarray(image)


def _check_mask(mask, name="mask"):
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"{name} must be a numpy array (H, W) of uint8, got {type(mask).__name__}")
    if mask.dtype == np.bool_:
        mask = mask.astype(np.uint8) * 255
    if mask.dtype != np.uint8:
        raise TypeError(f"{name} must have dtype uint8 (0 or 255) or bool, got {mask.dtype}")
    if mask.ndim != 2:
        raise ValueError(f"{name} must have shape (H, W), got {mask.shape}")
    if mask.size == 0:
        raise ValueError(f"{name} is empty: shape {mask.shape}")
    return np.ascontiguousarray(mask)


def _check_ranges(ranges):
    try:
        boxes = [HSVRange(tuple(int(v) for v in lower), tuple(int(v) for v in upper)) for lower, upper in ranges]
    except (TypeError, ValueError):
        raise TypeError(
            f"ranges must be a sequence of (lower, upper) HSV triples like vision.RED, got {ranges!r}"
        ) from None
    if not boxes:
        raise ValueError("ranges must hold at least one (lower, upper) pair, got none")
    for box in boxes:
        if len(box.lower) != 3 or len(box.upper) != 3:
            raise ValueError(f"each HSV bound must have 3 values (H, S, V), got {box}")
    return boxes


def _check_kernel_size(kernel_size):
    if isinstance(kernel_size, bool) or not isinstance(kernel_size, (int, np.integer)):
        raise TypeError(f"kernel_size must be an odd positive int, got {kernel_size!r}")
    if kernel_size <= 0 or kernel_size % 2 == 0:
        raise ValueError(f"kernel_size must be an odd positive int (e.g. 5), got {kernel_size}")
    return int(kernel_size)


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
    bgr = _check_bgr(bgr)
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    mask = np.zeros(hsv.shape[:2], np.uint8)
    for lower, upper in _check_ranges(ranges):
        mask |= cv2.inRange(hsv, np.array(lower, np.uint8), np.array(upper, np.uint8))
    return mask


def clean_mask(mask, kernel_size=5):
    """Remove specks (open) and fill small holes (close) with a square kernel of ones.

    Parameters
    ----------
    mask : ndarray, (H, W) uint8 or bool
    kernel_size : int
        Side of the square kernel in pixels, odd; the article uses 5.

    Returns
    -------
    ndarray, (H, W) uint8 of 0/255
    """
    mask = _check_mask(mask)
    kernel = np.ones((_check_kernel_size(kernel_size),) * 2, np.uint8)
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(opened, cv2.MORPH_CLOSE, kernel)


def largest_blob(mask, min_area=0.0):
    """The external contour of largest area in ``mask``, or ``None``.

    Contours with an area below ``min_area`` (pixels) are ignored.
    """
    mask = _check_mask(mask)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    largest = max(contours, key=cv2.contourArea)
    if cv2.contourArea(largest) < min_area:
        return None
    return largest


def centroid(contour):
    """Centroid ``(x, y)`` in pixels of a contour from its image moments, or ``None`` if m00 == 0."""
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
    if not np.isfinite(min_area) or min_area < 0:
        raise ValueError(f"min_area must be a finite number of pixels >= 0, got {min_area!r}")
    kernel_size = _check_kernel_size(kernel_size)
    mask = clean_mask(hsv_mask(bgr, ranges), kernel_size)
    contour = largest_blob(mask, min_area)
    if contour is None:
        return None
    center = centroid(contour)
    if center is None:
        return None
    return Target(x=float(center[0]), y=float(center[1]), area=float(cv2.contourArea(contour)))


def draw_target(bgr, target):
    """An annotated copy of ``bgr``: a green dot and "Target: (cx, cy)", like the article's window.

    ``target`` may be ``None`` (then the copy says "no target").
    """
    canvas = _check_bgr(bgr).copy()
    scale = max(canvas.shape[1] / 640, 0.4)
    if target is None:
        cv2.putText(canvas, "no target", (10, int(30 * scale)), cv2.FONT_HERSHEY_SIMPLEX,
                    0.7 * scale, (0, 0, 255), max(1, round(2 * scale)))
        return canvas
    cx, cy = int(target.x), int(target.y)
    cv2.circle(canvas, (cx, cy), max(2, round(5 * scale)), (0, 255, 0), -1)
    cv2.putText(canvas, f"Target: ({cx}, {cy})", (cx + 10, max(cy - 10, 15)), cv2.FONT_HERSHEY_SIMPLEX,
                0.6 * scale, (0, 255, 0), max(1, round(2 * scale)))
    return canvas
