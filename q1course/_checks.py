"""Argument checks shared by the whole package: a bad value gets an error that names it.

One rule everywhere: ``TypeError`` when the argument is of the wrong kind (a string for a number, a
float for a pixel count, a list for an image), ``ValueError`` when it is of the right kind but out
of range. Every message names the argument, says what was expected and shows what was given.
"""

import math
import operator

import numpy as np


def _bounds(minimum, maximum, strict):
    low = "" if minimum is None else f"{'>' if strict else '>='} {minimum}"
    high = "" if maximum is None else f"{'<' if strict else '<='} {maximum}"
    return " and ".join(part for part in (low, high) if part)


def _out_of(value, minimum, maximum, strict):
    if strict:
        return (minimum is not None and value <= minimum) or (
            maximum is not None and value >= maximum
        )
    return (minimum is not None and value < minimum) or (maximum is not None and value > maximum)


def real_number(name, value, *, minimum=None, maximum=None, strict=False, allow_inf=False):
    """``value`` as a float, finite unless ``allow_inf``, within ``minimum``..``maximum``.

    The bounds are inclusive, or exclusive with ``strict``. Bools and strings are not numbers;
    numpy scalars (``np.float32``, ``np.int64``) are.
    """
    if isinstance(value, (bool, np.bool_, str, bytes)) or not hasattr(value, "__float__"):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if _out_of(value, minimum, maximum, strict):
        raise ValueError(f"{name} must be {_bounds(minimum, maximum, strict)}, got {value!r}")
    return value


def integer(name, value, *, minimum=None, maximum=None):
    """``value`` as an int (Python or numpy integer, not a bool or a float) within the bounds."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be an int, got {value!r}")
    try:
        number = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be an int, got {value!r}") from None
    if _out_of(number, minimum, maximum, False):
        raise ValueError(f"{name} must be an int {_bounds(minimum, maximum, False)}, got {value!r}")
    return number


_HSV_CHANNELS = (
    ("hue (degrees / 2 in OpenCV)", 179),
    ("saturation", 255),
    ("value", 255),
)


def hsv_ranges(name, value):
    """``value`` as a tuple of inclusive ``(lower, upper)`` boxes of OpenCV 8-bit HSV ints.

    Each bound is (H, S, V) with hue 0..179 (degrees / 2) and saturation, value 0..255, and
    lower <= upper in every channel: an inverted box matches nothing (red's hue wrap needs two
    boxes, like ``vision.RED``), and OpenCV's ``inRange`` would take either silently.
    """
    try:
        boxes = [(tuple(lower), tuple(upper)) for lower, upper in value]
    except (TypeError, ValueError):
        raise TypeError(
            f"{name} must be a sequence of (lower, upper) HSV triples like vision.RED, "
            f"got {value!r}"
        ) from None
    if not boxes:
        raise ValueError(f"{name} must hold at least one (lower, upper) pair, got none")
    checked = []
    for i, box in enumerate(boxes):
        for which, bound in zip(("lower", "upper"), box):
            if len(bound) != 3:
                raise ValueError(f"{name}[{i}] {which} must have 3 values (H, S, V), got {bound!r}")
        lower, upper = (
            tuple(
                integer(f"{name}[{i}] {which} {channel}", v, minimum=0, maximum=top)
                for (channel, top), v in zip(_HSV_CHANNELS, bound)
            )
            for which, bound in zip(("lower", "upper"), box)
        )
        for (channel, _), low, high in zip(_HSV_CHANNELS, lower, upper):
            if low > high:
                raise ValueError(
                    f"{name}[{i}]: lower {channel} must be <= upper (an inverted box matches "
                    f"nothing; a hue range across 179/0 takes two boxes, like vision.RED), got "
                    f"{low} > {high}"
                )
        checked.append((lower, upper))
    return tuple(checked)


def one_of(name, value, choices):
    """``value`` if it is one of ``choices``, else ValueError listing them."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")
    return value


def instance_of(name, value, kind, expected):
    """``value`` if it is an instance of ``kind``; ``expected`` describes it in the message."""
    if not isinstance(value, kind):
        raise TypeError(f"{name} must be {expected}, got {type(value).__name__}")
    return value


def function(name, value, expected):
    """``value`` if it is callable; ``expected`` describes its signature in the message."""
    if not callable(value):
        raise TypeError(f"{name} must be callable {expected}, got {value!r}")
    return value


def bgr_image(name, value):
    """``value`` as a C-contiguous uint8 array of shape (H, W, 3), H and W > 0."""
    if not isinstance(value, np.ndarray):
        raise TypeError(
            f"{name} must be a numpy array (H, W, 3) of uint8, got {type(value).__name__}"
        )
    if value.dtype != np.uint8:
        raise TypeError(f"{name} must have dtype uint8 (0..255 per channel), got {value.dtype}")
    if value.ndim != 3 or value.shape[2] != 3:
        hint = " (a grayscale image; colour detection needs BGR)" if value.ndim == 2 else ""
        raise ValueError(f"{name} must have shape (H, W, 3) in BGR order, got {value.shape}{hint}")
    if value.shape[0] == 0 or value.shape[1] == 0:
        raise ValueError(f"{name} is empty: shape {value.shape}")
    return np.ascontiguousarray(value)


def mask(name, value):
    """``value`` as a C-contiguous uint8 (H, W) array; a bool mask becomes 0/255."""
    if not isinstance(value, np.ndarray):
        raise TypeError(f"{name} must be a numpy array (H, W) of uint8, got {type(value).__name__}")
    if value.dtype == np.bool_:
        value = value.astype(np.uint8) * 255
    if value.dtype != np.uint8:
        raise TypeError(f"{name} must have dtype uint8 (0 or 255) or bool, got {value.dtype}")
    if value.ndim != 2:
        raise ValueError(f"{name} must have shape (H, W), got {value.shape}")
    if value.size == 0:
        raise ValueError(f"{name} is empty: shape {value.shape}")
    return np.ascontiguousarray(value)


def detection(value, source="detector"):
    """What a detector returned: ``None`` or a target with finite ``.x``, ``.y`` (pixels)."""
    if value is None:
        return None
    try:
        x, y = float(value.x), float(value.y)
    except (AttributeError, TypeError, ValueError):
        raise TypeError(
            f"{source} must return a Target (with .x, .y in pixels) or None, got {value!r}"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(
            f"{source} returned a target at non-finite pixels ({x}, {y}); return None for no target"
        )
    return value
