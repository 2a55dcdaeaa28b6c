"""Faster ways to the article's detection (lesson 6), each giving the same answer or saying why not.

:func:`q1course.vision.find_target` is the article's detector written plainly. The variants here
cut its work in four different ways, one lesson step each:

* :func:`one_range_mask` / :func:`find_target_one_range`: one 3-channel ``inRange`` minus the hue
  gap instead of two ``inRange`` and an OR (the same pixels, see :func:`hue_gap`);
* :class:`Tracker`: search a window around the last target, the full frame only when the window
  cannot answer (a region of interest);
* :func:`find_target_downscaled`: detect on an image ``factor`` times smaller, centroid mapped back;
* :func:`color_table` / :func:`find_target_lut`: one table lookup per pixel instead of the colour
  conversion and the thresholds.
"""

import math
from dataclasses import dataclass

import cv2
import numpy as np

from q1course import _checks, vision
from q1course.vision import RED, Target

_MORPHOLOGY_REACH = 8
"""Pixels from a window's edge that open-then-close (5x5: 2 px per erosion or dilation, four of
them) can change compared with the same pixels seen in the full frame."""


@dataclass(frozen=True)
class Agreement:
    """How a detector's answers compare with the article's on the same frames.

    Attributes
    ----------
    frames : int
        Frames compared.
    both_seen : int
        Frames where both found a target.
    max_px : float
        Largest centroid difference (pixels, either axis) over those frames; 0 if there are none.
    only_reference, only_candidate : tuple of int
        Indices of frames where only the article's detector, or only the candidate, found one.
    beyond_1px : tuple of int
        Indices of frames seen by both whose centroids differ by more than 1 px.
    """

    frames: int
    both_seen: int
    max_px: float
    only_reference: tuple
    only_candidate: tuple
    beyond_1px: tuple

    @property
    def agrees(self):
        """Within 1 px wherever both see the ball, and lost on the same frames."""
        return not (self.only_reference or self.only_candidate or self.beyond_1px)


def agreement(candidate, frames, reference=vision.find_target):
    """Compare ``candidate`` (``bgr -> Target | None``, called once per frame in order, so a
    tracker's memory works) with ``reference`` on ``frames`` (a sequence of BGR images)."""
    _checks.function("candidate", candidate, "bgr -> Target | None")
    _checks.function("reference", reference, "bgr -> Target | None")
    both, worst, only_ref, only_new, beyond = 0, 0.0, [], [], []
    for k, image in enumerate(frames):
        expected, got = reference(image), candidate(image)
        if expected is None or got is None:
            if expected is not None:
                only_ref.append(k)
            elif got is not None:
                only_new.append(k)
            continue
        both += 1
        error = max(abs(got.x - expected.x), abs(got.y - expected.y))
        worst = max(worst, error)
        if error > 1.0:
            beyond.append(k)
    return Agreement(
        len(frames), both, float(worst), tuple(only_ref), tuple(only_new), tuple(beyond)
    )


# --- step 1: one inRange minus the hue gap -------------------------------------------------------
def hue_gap(ranges=RED):
    """The hues no box covers, ``(first, last)``, when that is one interval and all boxes share
    their S and V bounds; else ``None``.

    For the article's :data:`~q1course.vision.RED` it is ``(11, 159)``: red is "S and V in bounds"
    minus "hue in 11..159", which is one 3-channel ``inRange`` and one 1-channel ``inRange``.
    """
    boxes = vision._check_ranges(ranges)
    if len(boxes) < 2:
        return None
    (_, *sv_low), (_, *sv_high) = boxes[0]
    if any(list(lower[1:]) != sv_low or list(upper[1:]) != sv_high for lower, upper in boxes):
        return None
    covered = np.zeros(180, bool)  # 8-bit OpenCV hue is 0..179
    for lower, upper in boxes:
        covered[lower[0] : upper[0] + 1] = True
    left_out = np.flatnonzero(~covered)
    if left_out.size == 0 or left_out[-1] - left_out[0] + 1 != left_out.size:
        return None
    return int(left_out[0]), int(left_out[-1])


def one_range_mask(bgr, ranges=RED):
    """The same 0/255 mask as :func:`q1course.vision.hsv_mask`, with one fewer full-image pass.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
    ranges : sequence of (lower, upper)
        HSV boxes; when they have no single hue gap (see :func:`hue_gap`) they are OR-ed as in
        :mod:`~q1course.vision`.

    Returns
    -------
    ndarray, (H, W) uint8
    """
    bgr = _checks.bgr_image("bgr", bgr)
    boxes = vision._check_ranges(ranges)
    return _one_range_mask(bgr, boxes, hue_gap(boxes))


def _one_range_mask(bgr, boxes, gap):
    if gap is None:
        return vision._hsv_mask(bgr, boxes)
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    (_, s_low, v_low), (_, s_high, v_high) = boxes[0]
    mask = cv2.inRange(hsv, (0, s_low, v_low), (255, s_high, v_high))
    in_gap = cv2.inRange(cv2.extractChannel(hsv, 0), gap[0], gap[1])
    # 0/255 masks: the saturating subtraction is "and not".
    return cv2.subtract(mask, in_gap, dst=mask)


def _target_of(mask, min_area, scale=1, offset=(0, 0)):
    """The largest blob's Target, in full-image pixels: ``offset + scale * (x, y)``."""
    contour, area = vision._largest_blob(mask, min_area)
    if contour is None:
        return None
    center = vision.centroid(contour)
    if center is None:
        return None
    return Target(
        x=offset[0] + scale * center[0],
        y=offset[1] + scale * center[1],
        area=scale * scale * area,
    )


def _settings(ranges, kernel_size, min_area):
    return (
        vision._check_ranges(ranges),
        vision._check_kernel_size(kernel_size),
        _checks.real_number("min_area", min_area, minimum=0),
    )


def find_target_one_range(bgr, ranges=RED, kernel_size=5, min_area=0.0):
    """:func:`q1course.vision.find_target` with :func:`one_range_mask`: the same Target, faster.

    Parameters and return as :func:`q1course.vision.find_target`.
    """
    boxes, kernel_size, min_area = _settings(ranges, kernel_size, min_area)
    mask = _one_range_mask(_checks.bgr_image("bgr", bgr), boxes, hue_gap(boxes))
    return _target_of(vision._clean_mask(mask, kernel_size), min_area)


# --- step 2: a region of interest around the last target ------------------------------------------
class Tracker:
    """The article's detector with a memory: search a window around the last target first.

    Each call searches a square window centred on the previous centroid, ``grow`` ball radii
    (from the blob's area) plus ``margin`` pixels on each side. It keeps the window's answer
    only when nothing red touches the window's inner edges (the last
    ``_MORPHOLOGY_REACH + 1`` = 9 pixels, where open/close can differ from the full frame's and a
    blob may continue outside). Otherwise, and whenever there is no previous target, it searches
    the full frame. Then its answer is :func:`q1course.vision.find_target`'s, except when a red
    blob bigger than the tracked one lies wholly outside the window: the tracker keeps the one it
    follows, the article's detector jumps to the bigger one.

    Parameters
    ----------
    ranges, kernel_size, min_area
        As :func:`q1course.vision.find_target`.
    grow : float
        Half-width of the window in ball radii, >= 1.
    margin : int
        Extra pixels on each side of the window, >= 0 (how far the ball may move in a frame).

    Attributes
    ----------
    full_searches, window_searches : int
        Calls answered by the full frame, and by the window alone, since the last :meth:`reset`.
    window : tuple or None
        ``(x0, y0, x1, y1)`` in pixels (end exclusive) of the last window tried, or None.
    """

    def __init__(self, ranges=RED, kernel_size=5, min_area=0.0, grow=2.0, margin=24):
        self._boxes, self._kernel_size, self._min_area = _settings(ranges, kernel_size, min_area)
        self._gap = hue_gap(self._boxes)
        self.grow = _checks.real_number("grow", grow, minimum=1)
        self.margin = _checks.integer("margin", margin, minimum=0)
        self.reset()

    def reset(self):
        """Forget the last target and zero the counters (a new episode)."""
        self._last = None
        self.window = None
        self.full_searches = 0
        self.window_searches = 0

    def find_target(self, bgr):
        """The Target in ``bgr`` (H, W, 3) uint8 BGR, or None; see the class for when it differs
        from :func:`q1course.vision.find_target`."""
        bgr = _checks.bgr_image("bgr", bgr)
        found = None
        if self._last is not None:
            found = self._search_window(bgr)
        if found is None:
            self.window = None
            self.full_searches += 1
            found = self._detect(bgr)
        else:
            self.window_searches += 1
        self._last = found
        return found

    def _detect(self, bgr, offset=(0, 0)):
        mask = vision._clean_mask(_one_range_mask(bgr, self._boxes, self._gap), self._kernel_size)
        return _target_of(mask, self._min_area, offset=offset)

    def _search_window(self, bgr):
        height, width = bgr.shape[:2]
        self.window = _window(self._last, width, height, self.grow, self.margin)
        return _window_target(
            bgr, self.window, self._boxes, self._gap, self._kernel_size, self._min_area
        )


def _window(last, width, height, grow, margin):
    """``(x0, y0, x1, y1)``, end exclusive: ``grow`` radii of ``last`` plus ``margin`` px around
    its centroid, clipped to the image."""
    half = grow * math.sqrt(last.area / math.pi) + margin
    return (
        max(0, int(last.x - half)),
        max(0, int(last.y - half)),
        min(width, int(last.x + half) + 1),
        min(height, int(last.y + half) + 1),
    )


def _window_target(bgr, window, boxes, gap, kernel_size, min_area):
    """The largest blob in ``window`` in full-image pixels; None when there is none or when
    anything red touches an inner edge of the window."""
    height, width = bgr.shape[:2]
    x0, y0, x1, y1 = window
    crop = np.ascontiguousarray(bgr[y0:y1, x0:x1])
    mask = vision._clean_mask(_one_range_mask(crop, boxes, gap), kernel_size)
    # Inner edges only: at an image edge the window sees what the full frame sees.
    edge = _MORPHOLOGY_REACH + 1
    inner = np.zeros_like(mask)
    if x0 > 0:
        inner[:, :edge] = 255
    if x1 < width:
        inner[:, -edge:] = 255
    if y0 > 0:
        inner[:edge, :] = 255
    if y1 < height:
        inner[-edge:, :] = 255
    if cv2.countNonZero(cv2.bitwise_and(mask, inner)):
        return None  # something red crosses the window's edge: only the full frame can tell
    return _target_of(mask, min_area, offset=(x0, y0))


# --- step 3: a smaller image ------------------------------------------------------------------
def find_target_downscaled(bgr, factor=2, ranges=RED, min_area=0.0):
    """Detect on every ``factor``-th pixel of every ``factor``-th row, centroid mapped back.

    The kernel shrinks with the image (5 px at full size -> ``5 // factor``, made odd), so specks
    are judged at about the same size in full-image pixels. Small blobs (a far ball) vanish
    sooner, and centroids move by a fraction of a pixel.

    Parameters
    ----------
    bgr : ndarray, (H, W, 3) uint8
    factor : int
        Take one pixel in ``factor`` along each axis, >= 1 (1 is the article's detector).
    ranges, min_area
        As :func:`q1course.vision.find_target` (``min_area`` in full-image pixels).

    Returns
    -------
    Target or None
        Centroid in full-image pixels (sample ``i`` is pixel ``factor * i``) and area in
        full-image pixels (``factor**2`` times the small blob's).
    """
    bgr = _checks.bgr_image("bgr", bgr)
    factor = _checks.integer("factor", factor, minimum=1)
    boxes, _, min_area = _settings(ranges, 5, min_area)
    small = np.ascontiguousarray(bgr[::factor, ::factor])
    kernel_size = max(1, 5 // factor) | 1
    mask = vision._clean_mask(_one_range_mask(small, boxes, hue_gap(boxes)), kernel_size)
    return _target_of(mask, min_area / factor**2, scale=factor)


# --- step 4: a lookup table ----------------------------------------------------------------------
def color_table(ranges=RED):
    """Whether each of the 2**24 BGR colours is in ``ranges``: index ``b + 256 g + 65536 r``.

    Built once (about 0.2 s, 16 MB) by converting every colour with OpenCV, so it gives exactly
    :func:`q1course.vision.hsv_mask`'s pixels.

    Returns
    -------
    ndarray, (2**24,) uint8 of 0/255
    """
    boxes = vision._check_ranges(ranges)
    levels = np.arange(256, dtype=np.uint8)
    every_colour = np.empty((256, 256, 256, 3), np.uint8)  # [r, g, b] -> (b, g, r)
    every_colour[..., 0] = levels
    every_colour[..., 1] = levels[:, None]
    every_colour[..., 2] = levels[:, None, None]
    return vision._hsv_mask(every_colour.reshape(4096, 4096, 3), boxes).reshape(-1)


def lut_mask(bgr, table):
    """The mask of ``bgr`` (H, W, 3) uint8 by one lookup per pixel in ``table``
    (:func:`color_table`).

    Returns
    -------
    ndarray, (H, W) uint8
    """
    bgr = _checks.bgr_image("bgr", bgr)
    if not (isinstance(table, np.ndarray) and table.shape == (1 << 24,)):
        raise TypeError(
            "table must be the (16777216,) uint8 array fast.color_table() returns, "
            f"got {type(table).__name__} {getattr(table, 'shape', '')}"
        )
    return _lut_mask(bgr, table)


def _lut_mask(bgr, table):
    # BGRA viewed as little-endian uint32 is b + 256 g + 65536 r + 2**24 * 255: drop the alpha.
    codes = cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA).view(np.uint32)[..., 0]
    np.bitwise_and(codes, 0xFFFFFF, out=codes)
    return table[codes]


def find_target_lut(bgr, table, kernel_size=5, min_area=0.0):
    """:func:`q1course.vision.find_target` with the colour test done by ``table``
    (:func:`color_table` for the ranges wanted): the same Target."""
    bgr = _checks.bgr_image("bgr", bgr)
    _, kernel_size, min_area = _settings(RED, kernel_size, min_area)
    mask = lut_mask(bgr, table)
    return _target_of(vision._clean_mask(mask, kernel_size), min_area)
