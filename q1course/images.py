"""The course's test images (``q1course/assets/images``) and their ground truth.

Rendered by ``assets/render_images.py`` from the simulated world: the robot camera's view (640x480
BGR) of the red ball in various scenes, the ball's visible pixels from MuJoCo's segmentation, and
``ground_truth.json`` (visible-pixel centroid and area, true bearing and distance).
"""

import json
from dataclasses import dataclass
from functools import lru_cache

import cv2

from q1course import ASSETS
from q1course._checks import one_of

IMAGES = ASSETS / "images"


@dataclass(frozen=True)
class GroundTruth:
    """What the simulator knows about the ball in one test image.

    Attributes
    ----------
    description : str
    ball_visible : bool
    area_px : int
        Number of the ball's visible pixels.
    centroid_x, centroid_y : float or None
        Mean column and row of those pixels (None when the ball is not visible).
    bearing_rad : float
        True horizontal angle of the ball centre from the optical axis (rad, positive left).
    distance_m : float
        Distance from the robot's centre to the ball's centre (metres).
    lighting : float
        Light scale the image was rendered with (1.0 is normal).
    """

    description: str
    ball_visible: bool
    area_px: int
    centroid_x: float | None
    centroid_y: float | None
    bearing_rad: float
    distance_m: float
    lighting: float


@lru_cache(maxsize=1)
def _truth_table():
    with open(IMAGES / "ground_truth.json") as f:
        return {name: GroundTruth(**fields) for name, fields in json.load(f).items()}


def names():
    """Names of the test images, in the order they were rendered."""
    return list(_truth_table())


def ground_truth(name):
    """The :class:`GroundTruth` of test image ``name``."""
    table = _truth_table()
    return table[one_of("name", name, table)]


def _read(path, flags):
    image = cv2.imread(str(path), flags)
    if image is None:  # cv2.imread says nothing when a file is missing or unreadable
        raise FileNotFoundError(
            f"test image {path} is missing or unreadable: run python assets/render_images.py"
        )
    return image


def load(name):
    """Test image ``name`` as BGR uint8, shape (480, 640, 3)."""
    ground_truth(name)
    return _read(IMAGES / f"{name}.png", cv2.IMREAD_COLOR)


def load_mask(name):
    """The ball's visible pixels in test image ``name``: uint8 (480, 640) of 0/255."""
    ground_truth(name)
    return _read(IMAGES / f"{name}_mask.png", cv2.IMREAD_GRAYSCALE)
