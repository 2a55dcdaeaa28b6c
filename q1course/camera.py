"""Pinhole camera intrinsics and pixel <-> bearing.

MuJoCo describes a camera by its vertical field of view ``fovy`` (degrees) and the image size;
pixels are square, so ``fx == fy``. Pixel coordinates are OpenCV's: column ``x`` grows to the
right, row ``y`` downwards, pixel centres at whole numbers, so the optical axis passes through
``((width - 1) / 2, (height - 1) / 2)`` — the article's ``image_center_x = 320`` rounds this.
"""

import math
from dataclasses import dataclass

import numpy as np

from q1course import _checks


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels.

    Attributes
    ----------
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels (column, row).
    width, height : int
        Image size in pixels.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_fovy(cls, fovy_deg, width, height):
        """Intrinsics of a MuJoCo camera with vertical field of view ``fovy_deg`` (degrees)."""
        fovy_deg = _checks.real_number("fovy_deg", fovy_deg, minimum=0, maximum=180, strict=True)
        width = _checks.integer("width", width, minimum=1)
        height = _checks.integer("height", height, minimum=1)
        f = (height / 2) / math.tan(math.radians(fovy_deg) / 2)
        return cls(fx=f, fy=f, cx=(width - 1) / 2, cy=(height - 1) / 2, width=width, height=height)

    @property
    def hfov(self):
        """Horizontal field of view in radians."""
        return 2 * math.atan(self.width / 2 / self.fx)

    @property
    def vfov(self):
        """Vertical field of view in radians."""
        return 2 * math.atan(self.height / 2 / self.fy)

    def scaled(self, width, height):
        """The same lens at another resolution (same field of view, fewer or more pixels)."""
        return Intrinsics.from_fovy(math.degrees(self.vfov), width, height)


Q1_FOVY_DEG = 48.8
"""Vertical field of view of the Q1's camera (a Raspberry Pi Camera v2: 62.2 x 48.8 degrees)."""

Q1_CAMERA = Intrinsics.from_fovy(Q1_FOVY_DEG, 640, 480)
"""The simulated Q1's forward camera at 640 x 480 (fx = fy = 529.08 pixels)."""


def _check_intrinsics(intrinsics):
    _checks.instance_of(
        "intrinsics", intrinsics, Intrinsics, "a camera.Intrinsics (e.g. camera.Q1_CAMERA)"
    )


def _as_floats(values, name, unit):
    try:
        if values is None:  # numpy would quietly make it NaN
            raise TypeError
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            f"{name} must be a number or an array of numbers ({unit}), got {values!r}"
        ) from None
    return array


def bearing(x, intrinsics=Q1_CAMERA):
    """Horizontal angle of pixel column ``x`` from the optical axis.

    Parameters
    ----------
    x : float or array_like
        Pixel column(s).
    intrinsics : Intrinsics
        The camera; default the Q1's at 640 x 480.

    Returns
    -------
    float or ndarray
        Angle in radians, positive to the left (counter-clockwise seen from above, like ROS's yaw).
    """
    _check_intrinsics(intrinsics)
    values = _as_floats(x, "x", "pixel columns")
    result = np.arctan2(intrinsics.cx - values, intrinsics.fx)
    return float(result) if result.ndim == 0 else result


def pixel_of_bearing(angle, intrinsics=Q1_CAMERA):
    """Pixel column at which a point at horizontal ``angle`` appears.

    Parameters
    ----------
    angle : float or array_like
        Horizontal angle(s) from the optical axis in radians, positive to the left; within
        +-pi/2 (a point beside or behind the camera has no pixel).
    intrinsics : Intrinsics
        The camera; default the Q1's at 640 x 480.

    Returns
    -------
    float or ndarray
        Pixel column(s); outside ``[-0.5, width - 0.5]`` when the angle is outside the view.
    """
    _check_intrinsics(intrinsics)
    values = _as_floats(angle, "angle", "radians")
    if np.any(np.abs(values) >= np.pi / 2):
        raise ValueError(
            f"angle must lie within +-pi/2 rad (in front of the camera), got {angle!r}"
        )
    result = intrinsics.cx - intrinsics.fx * np.tan(values)
    return float(result) if result.ndim == 0 else result
