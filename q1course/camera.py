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


# --- depth: pixels to points, and the camera's place on the robot ----------------------------
# Frames follow ROS (REP 103 / 105): the camera's *optical* frame has x right, y down, z forward
# (what a pinhole's pixel geometry gives); camera_link and base_link have x forward, y left, z up.


def _check_depth(depth, intrinsics):
    if not isinstance(depth, np.ndarray) or depth.dtype.kind != "f":
        raise TypeError(
            f"depth must be a float numpy array (H, W) of metres, got "
            f"{type(depth).__name__} {getattr(depth, 'dtype', '')}"
        )
    expected = (intrinsics.height, intrinsics.width)
    if depth.shape != expected:
        raise ValueError(
            f"depth must have the intrinsics' shape (height, width) = {expected}, got {depth.shape}"
        )


def _check_pixel_mask(mask, shape):
    if not isinstance(mask, np.ndarray) or mask.dtype.kind not in "bui":
        raise TypeError(
            f"mask must be a bool or uint8 numpy array (H, W) (non-zero: keep), "
            f"got {type(mask).__name__}"
        )
    if mask.shape != shape:
        raise ValueError(f"mask must have the depth image's shape {shape}, got {mask.shape}")
    return mask.astype(bool, copy=False)


def backproject(depth, intrinsics, mask=None):
    """The 3-D points a depth image sees, in the camera's optical frame.

    Pixel ``(u, v)`` (column, row) with depth ``z`` is the point
    ``x = (u - cx) z / fx``, ``y = (v - cy) z / fy``, ``z`` — the pinhole model run backwards.

    Parameters
    ----------
    depth : ndarray, (H, W) float
        Depth along the optical axis in metres, as :meth:`q1course.sim.World.render_depth` gives
        it; pixels that are not finite and positive (NaN, +-inf, 0) have no point.
    intrinsics : Intrinsics
        The camera that took it (``(H, W)`` must be its ``(height, width)``).
    mask : ndarray, (H, W) bool or uint8, optional
        Only pixels where it is non-zero (e.g. a colour mask).

    Returns
    -------
    ndarray, (N, 3) float64
        Points in metres in the optical frame (x right, y down, z forward — ROS's convention for
        a camera's ``*_optical_frame``), one per valid pixel in row-major order (the order of
        ``np.nonzero``).
    """
    _check_intrinsics(intrinsics)
    _check_depth(depth, intrinsics)
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        keep &= _check_pixel_mask(mask, depth.shape)
    rows, cols = np.nonzero(keep)
    z = depth[rows, cols].astype(np.float64)
    return np.column_stack(
        ((cols - intrinsics.cx) * z / intrinsics.fx, (rows - intrinsics.cy) * z / intrinsics.fy, z)
    )


def _as_points(points, name="points"):
    array = _as_floats(points, name, "metres")
    if array.ndim not in (1, 2) or array.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (3,) or (N, 3) in metres, got {array.shape}")
    return array


def project(points, intrinsics):
    """Pixel ``(u, v)`` (column, row) where each optical-frame point appears: backproject's inverse.

    Parameters
    ----------
    points : array_like, (N, 3) or (3,)
        Points in metres in the optical frame, in front of the camera (``z > 0``).
    intrinsics : Intrinsics

    Returns
    -------
    ndarray, (N, 2) or (2,) float
        Pixel coordinates; outside the image when the point is outside the view.
    """
    _check_intrinsics(intrinsics)
    p = _as_points(points)
    if np.any(p[..., 2] <= 0):
        raise ValueError("points must lie in front of the camera (z > 0 in the optical frame)")
    return np.stack(
        (
            intrinsics.cx + intrinsics.fx * p[..., 0] / p[..., 2],
            intrinsics.cy + intrinsics.fy * p[..., 1] / p[..., 2],
        ),
        axis=-1,
    )


@dataclass(frozen=True, eq=False)
class Transform:
    """A rigid transform ``parent <- child``: ``p_parent = rotation @ p_child + translation``.

    ROS's TF names it the same way: ``base_link <- camera_link`` takes points seen in
    ``camera_link`` into ``base_link``. ``a @ b`` chains them (``a`` after ``b``).

    Attributes
    ----------
    rotation : ndarray, (3, 3)
        Orthonormal, determinant +1: the child's axes in the parent's coordinates (columns).
    translation : ndarray, (3,)
        The child's origin in the parent, metres.
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self):
        rotation = _as_floats(self.rotation, "rotation", "a 3x3 matrix")
        translation = _as_floats(self.translation, "translation", "metres")
        if (
            rotation.shape != (3, 3)
            or np.linalg.det(rotation) < 0
            or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-9)
        ):
            raise ValueError(f"rotation must be a 3x3 rotation matrix, got {self.rotation!r}")
        if translation.shape != (3,):
            raise ValueError(f"translation must have shape (3,) in metres, got {translation.shape}")
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "translation", translation)

    @classmethod
    def planar(cls, x, y, yaw, z=0.0):
        """``world <- base``: a robot at ``(x, y)`` m facing ``yaw`` rad, its origin ``z`` m up."""
        c, s = math.cos(yaw), math.sin(yaw)
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return cls(rotation, np.array([x, y, z], float))

    def apply(self, points):
        """``points`` ((N, 3) or (3,), metres, child frame) in the parent frame."""
        return _as_points(points) @ self.rotation.T + self.translation

    def inverse(self):
        """``child <- parent``."""
        return Transform(self.rotation.T, -self.rotation.T @ self.translation)

    def __matmul__(self, other):
        if not isinstance(other, Transform):
            return NotImplemented
        return Transform(
            self.rotation @ other.rotation, self.rotation @ other.translation + self.translation
        )

    def __repr__(self):
        return (
            f"Transform(rotation={np.round(self.rotation, 6).tolist()}, "
            f"translation={np.round(self.translation, 6).tolist()})"
        )


LINK_FROM_OPTICAL = Transform(
    np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]), np.zeros(3)
)
"""``camera_link <- optical frame``: optical z (forward) is link x, optical x (right) is -y."""

Q1_BASE_FROM_LINK = Transform(np.eye(3), np.array([0.085, 0.0, 0.035]))
"""The article's TF ``base_link <- camera_link`` on the Q1: the lens 8.5 cm ahead of the axle and
3.5 cm above it, looking straight ahead. ``base_link`` is the robot's body frame: between the wheel
axles at axle height (3.3 cm above the floor), x forward, y left, z up."""

Q1_BASE_FROM_CAMERA = Q1_BASE_FROM_LINK @ LINK_FROM_OPTICAL
"""``base_link <- camera optical frame``: takes :func:`backproject`'s points onto the robot."""
