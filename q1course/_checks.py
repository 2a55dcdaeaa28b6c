"""Argument checks shared by the stages: a bad value gets an error that names it."""

import math


def real_number(name, value, *, minimum=None, strict=False, allow_inf=False):
    """``value`` as a finite float (or infinite, if ``allow_inf``), optionally >= (> if ``strict``) ``minimum``.

    Raises TypeError for non-numbers (bools and strings included) and ValueError for values out of
    range, both naming the argument and showing what was given.
    """
    if isinstance(value, (bool, str)) or not hasattr(value, "__float__"):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (value < minimum or (strict and value == minimum)):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum}, got {value!r}")
    return value
