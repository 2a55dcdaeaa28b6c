"""The closed loop with a depth camera: the ball in metres, and stopping at a distance.

:class:`DepthDetector` plugs into :func:`q1course.loop.follow` like the article's detector: the
loop hands it the colour frame, it renders the matching depth frame from the same world (the
same instant and camera: a pixel-aligned RGB-D pair, as a depth camera's driver publishes) and
returns a :class:`Target3D` from :func:`q1course.points.find_ball_3d`.
:class:`~q1course.controller.StopAtDistance` then stops at a measured distance.
:func:`compare_stops` sets it against lesson 4's blob-area stop over seeds and scenarios.
"""

import math
from dataclasses import dataclass

import numpy as np

from q1course import camera, loop, points, sim, vision
from q1course._checks import real_number
from q1course.controller import StopAtDistance, article_controller

LENS_AHEAD = float(camera.Q1_BASE_FROM_LINK.translation[0])
"""How far the Q1's lens is ahead of the robot's centre, metres (0.085)."""


@dataclass(frozen=True)
class Target3D:
    """A detection with depth: what the loop's controller gets from :class:`DepthDetector`.

    Attributes
    ----------
    x, y : float
        Pixel (column, row) where the ball's centre projects.
    area : float
        Pixels of the ball's colour in the frame (the colour mask's count).
    distance : float
        Horizontal distance in metres from the robot's centre to the ball's centre.
    base_xyz : tuple of float
        The ball's centre in base_link, metres.
    """

    x: float
    y: float
    area: float
    distance: float
    base_xyz: tuple


class DepthDetector:
    """``bgr -> Target3D | None`` for :func:`q1course.loop.follow`, with the world's depth camera.

    Parameters
    ----------
    world : sim.World
        The world the loop runs (its depth camera is rendered on each call).
    noise, dropout : float
        Depth-sensor imperfections (:meth:`q1course.sim.World.render_depth`), default none.
    **find_kwargs
        Passed on to :func:`q1course.points.find_ball_3d` (``voxel``, ``eps``, ``min_points``...).
    """

    def __init__(self, world, noise=0.0, dropout=0.0, **find_kwargs):
        if not isinstance(world, sim.World):
            raise TypeError(f"world must be a q1course.sim.World, got {type(world).__name__}")
        self.world, self.noise, self.dropout = world, noise, dropout
        self.find_kwargs = find_kwargs
        self.last_ball = None

    def __call__(self, bgr):
        depth = self.world.render_depth(noise=self.noise, dropout=self.dropout)
        lens = self.world.intrinsics
        ball = points.find_ball_3d(bgr, depth, lens, **self.find_kwargs)
        self.last_ball = ball
        if ball is None:
            return None
        u, v = camera.project(ball.camera_xyz, lens)
        red = vision.clean_mask(vision.hsv_mask(bgr))
        return Target3D(
            x=float(u),
            y=float(v),
            area=float(np.count_nonzero(red)),
            distance=ball.distance,
            base_xyz=tuple(float(c) for c in ball.base_xyz),
        )


def blob_stop_area(intrinsics, stop_distance, radius=sim.BALL_RADIUS):
    """Lesson 4's stop rule: the blob area (pixels) of a ball ``stop_distance`` m from the robot.

    A ball of radius ``R`` at ``d`` metres from the lens looks like a disc of ``pi (fx R / d)^2``
    pixels; the lens is :data:`LENS_AHEAD` metres ahead of the robot's centre.
    """
    stop_distance = real_number("stop_distance", stop_distance, minimum=LENS_AHEAD, strict=True)
    return math.pi * (intrinsics.fx * radius / (stop_distance - LENS_AHEAD)) ** 2


def compare_stops(
    scenarios=("static", "moving", "distractor"),
    seeds=range(5),
    stop_distance=0.25,
    width=320,
    height=240,
    duration=12.0,
    camera_hz=30.0,
    noise=0.0,
    lighting=1.0,
):
    """Final distance error of the blob-area stop and the 3-D stop, one episode per start.

    Both use the article's steering for the camera (:func:`controller.article_controller`);
    ``"area"`` stops when the blob reaches :func:`blob_stop_area`, ``"3-D"`` when
    :func:`q1course.points.find_ball_3d` measures ``stop_distance`` (with depth ``noise``).
    ``lighting`` scales the lights (:meth:`q1course.sim.World.set_lighting`; 0.5 is dim).

    Returns
    -------
    list of dict
        ``scenario``, ``seed``, ``stop`` ("area" or "3-D"), ``final_distance`` (m, the
        simulator's truth at the end) and ``error`` (m, final distance minus ``stop_distance``).
    """
    rows = []
    for scenario in scenarios:
        for seed in seeds:
            with sim.World(seed=seed, scenario=scenario, width=width, height=height) as world:
                lens = world.intrinsics
                runs = {
                    "area": (
                        None,
                        article_controller(lens, stop_area=blob_stop_area(lens, stop_distance)),
                    ),
                    "3-D": (
                        DepthDetector(world, noise=noise),
                        StopAtDistance(article_controller(lens), stop_distance),
                    ),
                }
                for stop, (detector, controller) in runs.items():
                    world.reset()
                    world.set_lighting(lighting)
                    kwargs = {} if detector is None else {"detector": detector}
                    episode = loop.follow(
                        world,
                        controller=controller,
                        duration=duration,
                        camera_hz=camera_hz,
                        **kwargs,
                    )
                    final = float(episode.distance[-1])
                    rows.append(
                        {
                            "scenario": scenario,
                            "seed": int(seed),
                            "stop": stop,
                            "noise": noise,
                            "lighting": lighting,
                            "final_distance": final,
                            "error": final - stop_distance,
                        }
                    )
    return rows
