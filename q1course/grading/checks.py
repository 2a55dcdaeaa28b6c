"""Comparisons shared by the lessons' tasks: they explain a failure without the expected value."""

import math

import numpy as np

from .tasks import describe


def mask_problem(value, expected):
    """None if ``value`` is the same 0/255 uint8 mask as ``expected``, else why not."""
    if not isinstance(value, np.ndarray):
        return f"returned {describe(value)}; a numpy mask (H, W) of uint8 was expected"
    if value.shape != expected.shape:
        return f"returned shape {value.shape}; the mask must have the image's (H, W) = {expected.shape}"
    if value.dtype != np.uint8:
        return f"returned dtype {value.dtype}; the mask must be uint8 with values 0 and 255"
    extra = set(np.unique(value).tolist()) - {0, 255}
    if extra:
        return f"mask holds values other than 0 and 255 (e.g. {sorted(extra)[:3]})"
    wrong = int(np.count_nonzero(value != expected))
    if wrong:
        return f"{wrong} of {value.size} pixels differ from the reference mask"
    return None


def number(value):
    """``value`` as a float if it is a finite real number (bools, NaN and infinities are not), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def close(value, expected, abs_tol=0.0, rel_tol=0.0):
    """True if ``value`` is within ``abs_tol`` or ``rel_tol * max(|value|, |expected|)`` of ``expected``.

    The one comparison every numeric check uses: :func:`math.isclose`, which is False for NaN
    (``abs(nan - e) > tol`` is False too, so a "too far?" test would wave NaN through).
    """
    return math.isclose(value, expected, abs_tol=abs_tol, rel_tol=rel_tol)


def point_problem(value, expected, tolerance, what="(x, y)"):
    """Compare a returned point (or None) with the expected one, within ``tolerance`` pixels per axis."""
    if expected is None:
        return (
            None
            if value is None
            else f"returned {describe(value)}; None was expected (nothing to find)"
        )
    if value is None:
        return "returned None, but there is something to find"
    if not isinstance(value, list) or len(value) != len(expected):
        return f"returned {describe(value)}; a tuple {what} of numbers was expected"
    numbers = [number(v) for v in value]
    if any(n is None for n in numbers):
        return f"{what} must hold finite numbers"
    if not all(close(n, e, abs_tol=tolerance) for n, e in zip(numbers, expected)):
        return f"off by more than {tolerance:g} px in at least one coordinate"
    return None
