"""Render the course's test images from the simulated world, with ground truth.

Run from the repository root:  python assets/render_images.py
Writes q1course/assets/images/<name>.png (robot camera, 640x480), <name>_mask.png (the ball's visible pixels
from MuJoCo's segmentation rendering) and ground_truth.json. Software rendering is deterministic,
so running it again reproduces the files byte for byte (tests/test_assets.py checks one).
"""

import json
import math

import cv2
import numpy as np

from q1course import ASSETS
from q1course.camera import Q1_CAMERA
from q1course.sim import World

IMAGES = ASSETS / "images"
ROBOT = (-1.5, 0.0, 0.0)  # near the west wall, facing east along +x
HALF_HFOV = Q1_CAMERA.hfov / 2


def scenes(camera_xy):
    """name -> (description, ball (x, y), lighting scale, {prop: (x, y, yaw)}), seen from ``camera_xy``."""

    def _ahead(distance, bearing_deg=0.0):
        # A floor point ``distance`` metres from the camera at ``bearing_deg`` (positive left).
        angle = ROBOT[2] + math.radians(bearing_deg)
        return camera_xy[0] + distance * math.cos(angle), camera_xy[1] + distance * math.sin(angle)

    return {
        "test_ball": ("the article's test image: a red ball 1 m ahead", _ahead(1.0), 1.0, {}),
        "near": ("ball 0.35 m ahead", _ahead(0.35), 1.0, {}),
        "far": ("ball 3.5 m ahead", _ahead(3.5), 1.0, {}),
        "left": ("ball 1.2 m away, 20 degrees left", _ahead(1.2, 20), 1.0, {}),
        "right": ("ball 1.2 m away, 20 degrees right", _ahead(1.2, -20), 1.0, {}),
        "half_out": (
            "ball at the right edge, half out of frame",
            _ahead(1.0, -math.degrees(HALF_HFOV)),
            1.0,
            {},
        ),
        "dim": ("ball 1 m ahead in dim light (35 %)", _ahead(1.0), 0.35, {}),
        "bright": ("ball 1 m ahead in bright light (180 %)", _ahead(1.0), 1.8, {}),
        "second_red": (
            "ball and a smaller red block further away",
            _ahead(1.0, 8),
            1.0,
            {"red_block": (*_ahead(2.2, -12), 0.5)},
        ),
        "orange": (
            "ball beside an orange box",
            _ahead(1.2, 10),
            1.0,
            {"orange_box": (*_ahead(1.0, -10), 0.3)},
        ),
        "magenta": (
            "ball beside a magenta box",
            _ahead(1.2, -10),
            1.0,
            {"magenta_box": (*_ahead(1.0, 10), 0.3)},
        ),
        "occluded": (
            "ball half hidden behind a post",
            _ahead(1.2),
            1.0,
            {"occluder": (*_ahead(0.6, math.degrees(math.atan2(0.06, 0.6))), 0.0)},
        ),
        "no_ball": (
            "no ball in view (it is behind the robot)",
            _ahead(1.0, 180),
            1.0,
            {"orange_box": (*_ahead(1.3, 12), 0.3)},
        ),
    }


def render_scene(world, ball, lighting, props):
    """Place ball and props, and return (BGR image, ball mask)."""
    world.reset()
    world.place_robot(*ROBOT)
    world.place_ball(*ball)
    world.set_lighting(lighting)
    for name, (x, y, yaw) in props.items():
        world.place_prop(name, x, y, yaw)
    return world.render(), world.ball_mask()


def ground_truth(mask, world, description, lighting):
    rows, cols = np.nonzero(mask)
    visible = len(rows) > 0
    return {
        "description": description,
        "ball_visible": visible,
        "area_px": int(len(rows)),
        "centroid_x": float(cols.mean()) if visible else None,
        "centroid_y": float(rows.mean()) if visible else None,
        "bearing_rad": world.ball_bearing(),
        "distance_m": world.ball_distance(),
        "lighting": lighting,
    }


def main():
    IMAGES.mkdir(parents=True, exist_ok=True)
    truth = {}
    with World(seed=0) as world:
        world.place_robot(*ROBOT)
        camera_xy = world.data.cam_xpos[world.model.camera("q1_camera").id][:2].copy()
        for name, (description, ball, lighting, props) in scenes(camera_xy).items():
            image, mask = render_scene(world, ball, lighting, props)
            cv2.imwrite(str(IMAGES / f"{name}.png"), image)
            cv2.imwrite(str(IMAGES / f"{name}_mask.png"), mask)
            truth[name] = ground_truth(mask, world, description, lighting)
            print(f"{name:12s} ball pixels {truth[name]['area_px']:6d}  {description}")
    with open(IMAGES / "ground_truth.json", "w") as f:
        json.dump(truth, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
