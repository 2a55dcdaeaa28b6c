"""The simulated world: the Q1 robot, a red ball and an arena in MuJoCo (Gazebo's place).

``World`` loads ``q1course/assets/models/arena.xml``, places robot and ball for a seeded scenario, steps the
physics, renders the robot's camera as a BGR uint8 image (what ``cv_bridge`` hands the article's
node) and gives ground truth: the ball's pixels from MuJoCo's segmentation rendering, its true
bearing and distance.
"""

import math
import weakref
from dataclasses import dataclass

import cv2
import numpy as np

from q1course import ASSETS, _gl
from q1course._checks import integer, one_of, real_number
from q1course.camera import Intrinsics
from q1course.kinematics import wrap_angle

_gl.choose_backend()
import mujoco  # noqa: E402  (MUJOCO_GL must be set first)

MODEL_PATH = ASSETS / "models" / "arena.xml"
SCENARIOS = ("static", "moving", "behind", "distractor")
PROPS = ("red_block", "orange_box", "magenta_box", "occluder")
BALL_RADIUS = 0.04
"""Radius of the red ball in metres."""
ARENA_HALF_SIZE = 2.5
"""Half the side of the square arena, metres (walls stand just outside)."""

_CAMERA = "q1_camera"
_TOP_CAMERA = "top"
_PARKED = np.array([0.0, 0.0, -1.0])  # under the floor: invisible from above, touching nothing
_PLACEABLE = ARENA_HALF_SIZE - 0.3  # keep robot and ball this far inside the walls, metres
_PATH_LIMIT = ARENA_HALF_SIZE - 0.1  # the moving ball's path keeps this far inside the walls, m


@dataclass(frozen=True)
class Pose2D:
    """A planar pose: position in metres, heading ``yaw`` in radians (counter-clockwise from +x)."""

    x: float
    y: float
    yaw: float


def _yaw_of(quat):
    w, x, y, z = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def _quat_of_yaw(yaw):
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class World:
    """The arena with the Q1 robot and the red ball.

    Parameters
    ----------
    seed : int
        Seeds the scenario's random placement (and the moving ball's path).
    scenario : str
        ``"static"`` (ball at rest somewhere in front of the robot), ``"moving"`` (ball driven along
        a smooth closed path), ``"behind"`` (ball behind the robot, out of view) or ``"distractor"``
        (static ball with orange, magenta and a smaller red object in view).
    width, height : int
        Size of the robot camera's images in pixels (the field of view stays 48.8 degrees vertical).

    Use it as a context manager, or call :meth:`close`, to free the renderers.
    """

    def __init__(self, seed=0, scenario="static", width=640, height=480):
        one_of("scenario", scenario, SCENARIOS)
        for name, value in (("width", width), ("height", height)):
            integer(name, value, minimum=16, maximum=4096)
        self.scenario = scenario
        self.width, self.height = int(width), int(height)
        self.model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        self.model.vis.global_.offwidth = max(self.width, 640)
        self.model.vis.global_.offheight = max(self.height, 640)
        self.data = mujoco.MjData(self.model)
        self._renderers = {}
        self._finalizer = weakref.finalize(self, _close_all, self._renderers)
        self._ids()
        self._light_defaults = (
            self.model.light_diffuse.copy(),
            self.model.vis.headlight.ambient.copy(),
            self.model.vis.headlight.diffuse.copy(),
        )
        self.reset(seed)

    def _ids(self):
        m = self.model
        self._robot_joint = m.joint("q1_root")
        self._ball_joint = m.joint("ball_root")
        self.ball_geom_id = m.geom("ball").id
        self._camera_id = m.camera(_CAMERA).id
        self._leash = m.equality("ball_leash").id
        self._ball_target = m.body("ball_target").mocapid[0]
        self._props = {name: m.body(name).mocapid[0] for name in PROPS}
        self._motors = (m.actuator("left_wheel_motor").id, m.actuator("right_wheel_motor").id)

    # --- the robot's geometry, read from the model -------------------------------------------
    @property
    def intrinsics(self):
        """Pinhole intrinsics of the robot camera at this world's image size."""
        return Intrinsics.from_fovy(
            float(self.model.cam_fovy[self._camera_id]), self.width, self.height
        )

    @property
    def wheel_radius(self):
        """Wheel radius in metres."""
        return float(self.model.geom("left_wheel").size[0])

    @property
    def track_width(self):
        """Distance between the wheel centres in metres."""
        m = self.model
        return float(np.linalg.norm(m.body("left_wheel").pos - m.body("right_wheel").pos))

    @property
    def max_wheel_speed(self):
        """Largest wheel speed the motors accept, rad/s."""
        return float(self.model.actuator_ctrlrange[self._motors[0], 1])

    @property
    def time(self):
        """Simulated time in seconds since the last reset."""
        return float(self.data.time)

    @property
    def timestep(self):
        """Physics step in seconds."""
        return float(self.model.opt.timestep)

    # --- scenario and placement --------------------------------------------------------------
    def reset(self, seed=None):
        """Start the scenario again; with ``seed`` given, a new seeded placement."""
        if seed is not None:
            integer("seed", seed, minimum=0)
            self.seed = int(seed)
        rng = np.random.default_rng(self.seed)
        mujoco.mj_resetData(self.model, self.data)
        self.set_lighting(1.0)
        for name in PROPS:
            self.hide_prop(name)
        self.data.eq_active[self._leash] = False
        self._path = None

        robot = Pose2D(*rng.uniform(-0.5, 0.5, 2), rng.uniform(-math.pi, math.pi))
        self.place_robot(robot.x, robot.y, robot.yaw)
        if self.scenario == "behind":
            self._place_ball_around(
                rng, robot, distance=(0.8, 1.6), bearing=(math.radians(140), math.radians(220))
            )
        else:
            self._place_ball_around(
                rng, robot, distance=(1.0, 2.0), bearing=(-math.radians(25), math.radians(25))
            )
        if self.scenario == "moving":
            self._start_path(rng)
        elif self.scenario == "distractor":
            self._place_distractors(rng, robot)
        mujoco.mj_forward(self.model, self.data)

    def _place_ball_around(self, rng, robot, distance, bearing):
        for _ in range(100):
            d, b = rng.uniform(*distance), rng.uniform(*bearing)
            x, y = robot.x + d * math.cos(robot.yaw + b), robot.y + d * math.sin(robot.yaw + b)
            if max(abs(x), abs(y)) < _PLACEABLE:
                self.place_ball(x, y)
                return
        raise RuntimeError(
            "could not place the ball inside the arena"
        )  # unreachable for this arena

    def _start_path(self, rng):
        """An ellipse through the ball's start, inside the walls, travelled at about 0.1 m/s."""
        start = self.ball_position()[:2]
        for _ in range(100):
            radius = rng.uniform(0.4, 0.7, 2)
            phase = rng.uniform(0, 2 * math.pi)
            center = start - radius * np.array([math.cos(phase), math.sin(phase)])
            # Redraw rather than move the centre: a moved ellipse would no longer pass the start.
            if np.all(np.abs(center) + radius <= _PATH_LIMIT):
                break
        else:
            raise RuntimeError("could not fit the ball's path inside the arena")  # unreachable here
        direction = rng.choice([-1.0, 1.0])
        self._path = (center, radius, phase, direction * 0.1 / radius.mean())
        self._move_ball_target()
        self.place_ball(*self.data.mocap_pos[self._ball_target][:2])
        self.data.eq_active[self._leash] = True

    def _move_ball_target(self):
        center, radius, phase, rate = self._path
        angle = phase + rate * self.data.time
        xy = center + radius * np.array([math.cos(angle), math.sin(angle)])
        self.data.mocap_pos[self._ball_target] = [xy[0], xy[1], BALL_RADIUS]

    def place_distractors(self):
        """Stand the distractor scenario's props in view of the robot where it stands now.

        Orange and magenta boxes beside the ball and a smaller red block behind it (seeded by the
        world's seed). Call it after moving robot or ball, or the props stay where the old pose
        had them, possibly in view and in the way.
        """
        self._place_distractors(np.random.default_rng([self.seed, 1]), self.robot_pose())

    def _place_distractors(self, rng, robot):
        """Orange and magenta boxes beside the ball and a smaller red block behind it, all in view."""
        ball = self.ball_position()
        ball_distance = math.hypot(ball[0] - robot.x, ball[1] - robot.y)
        ball_bearing = wrap_angle(math.atan2(ball[1] - robot.y, ball[0] - robot.x) - robot.yaw)
        in_view = math.radians(26)
        # Bearings at least 8 degrees from the ball and from each other, so nothing hides the ball.
        free = [
            b
            for b in np.radians(np.arange(-24, 25, 8.0))
            if abs(b - ball_bearing) > math.radians(8)
        ]
        bearings = rng.choice(free, size=3, replace=False)
        distances = (
            rng.uniform(0.6, 1.0) * ball_distance,
            rng.uniform(0.6, 1.0) * ball_distance,
            ball_distance + rng.uniform(0.6, 1.0),
        )
        for name, bearing, distance in zip(
            ("orange_box", "magenta_box", "red_block"), bearings, distances
        ):
            angle = robot.yaw + float(np.clip(bearing, -in_view, in_view))
            x = np.clip(robot.x + distance * math.cos(angle), -_PLACEABLE, _PLACEABLE)
            y = np.clip(robot.y + distance * math.sin(angle), -_PLACEABLE, _PLACEABLE)
            self.place_prop(name, x, y, yaw=rng.uniform(0, math.pi))

    def place_robot(self, x, y, yaw=0.0):
        """Put the robot at rest at ``(x, y)`` metres facing ``yaw`` radians."""
        adr = self._robot_joint.qposadr[0]
        self.data.qpos[adr : adr + 7] = [x, y, self.wheel_radius, *_quat_of_yaw(yaw)]
        dof = self._robot_joint.dofadr[0]
        self.data.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def place_ball(self, x, y):
        """Put the ball at rest on the floor at ``(x, y)`` metres."""
        adr = self._ball_joint.qposadr[0]
        self.data.qpos[adr : adr + 7] = [x, y, BALL_RADIUS, 1, 0, 0, 0]
        dof = self._ball_joint.dofadr[0]
        self.data.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def place_prop(self, name, x, y, yaw=0.0):
        """Stand prop ``name`` (one of :data:`PROPS`) on the floor at ``(x, y)`` metres."""
        if name not in self._props:
            raise ValueError(f"name must be one of {PROPS}, got {name!r}")
        half_height = self.model.geom_size[self.model.geom(name).id][2]
        self.data.mocap_pos[self._props[name]] = [x, y, half_height]
        self.data.mocap_quat[self._props[name]] = _quat_of_yaw(yaw)
        mujoco.mj_forward(self.model, self.data)

    def hide_prop(self, name):
        """Park prop ``name`` under the floor, out of every view."""
        if name not in self._props:
            raise ValueError(f"name must be one of {PROPS}, got {name!r}")
        self.data.mocap_pos[self._props[name]] = _PARKED
        mujoco.mj_forward(self.model, self.data)

    def set_lighting(self, scale):
        """Scale every light's brightness by ``scale`` (1.0 is the default lighting)."""
        real_number("scale", scale, minimum=0, maximum=3)
        diffuse, ambient, head = self._light_defaults
        self.model.light_diffuse[:] = np.clip(diffuse * scale, 0, 1)
        self.model.vis.headlight.ambient[:] = np.clip(ambient * scale, 0, 1)
        self.model.vis.headlight.diffuse[:] = np.clip(head * scale, 0, 1)

    # --- state -------------------------------------------------------------------------------
    def robot_pose(self):
        """The robot's planar pose (metres, radians)."""
        adr = self._robot_joint.qposadr[0]
        q = self.data.qpos[adr : adr + 7]
        return Pose2D(float(q[0]), float(q[1]), _yaw_of(q[3:7]))

    def ball_position(self):
        """The ball centre ``(x, y, z)`` in metres."""
        adr = self._ball_joint.qposadr[0]
        return self.data.qpos[adr : adr + 3].copy()

    def ball_distance(self):
        """Horizontal distance from the robot's centre to the ball's centre, metres."""
        pose, ball = self.robot_pose(), self.ball_position()
        return math.hypot(ball[0] - pose.x, ball[1] - pose.y)

    def ball_bearing(self):
        """True horizontal angle of the ball centre from the camera's optical axis (rad, + left)."""
        cam_pos = self.data.cam_xpos[self._camera_id]
        cam_rot = self.data.cam_xmat[self._camera_id].reshape(3, 3)
        rel = cam_rot.T @ (
            self.ball_position() - cam_pos
        )  # camera frame: x right, y up, -z forward
        return math.atan2(-rel[0], -rel[2])

    # --- acting and stepping -----------------------------------------------------------------
    def set_wheel_speeds(self, left, right):
        """Command the wheel motors in rad/s (clipped to +-:attr:`max_wheel_speed`).

        Returns the ``(left, right)`` speeds actually commanded.
        """
        limit = self.max_wheel_speed
        commanded = []
        for name, value in (("left", left), ("right", right)):
            real_number(f"{name} wheel speed (rad/s)", value)
            commanded.append(float(np.clip(value, -limit, limit)))
        self.data.ctrl[list(self._motors)] = commanded
        return tuple(commanded)

    def step(self, duration):
        """Advance the physics by ``duration`` seconds (whole steps, at least one).

        Afterwards positions, the camera pose and everything rendered are those of the new time
        (``mj_step`` leaves them at the state before its last integration).
        """
        real_number("duration", duration, minimum=0)
        steps = max(1, round(duration / self.timestep))
        if self._path is None:
            mujoco.mj_step(self.model, self.data, nstep=steps)
        else:
            for _ in range(steps):
                self._move_ball_target()
                mujoco.mj_step(self.model, self.data)
        # Recomputes what mj_step derived from the old state; the next mj_step would anyway, so
        # the trajectory is unchanged (bit for bit) and only what is seen is up to date.
        mujoco.mj_forward(self.model, self.data)

    # --- rendering ---------------------------------------------------------------------------
    def _renderer(self, height, width):
        key = (height, width)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.model, height, width)
        return self._renderers[key]

    def render(self):
        """The robot camera's image, ``(height, width, 3)`` uint8 in BGR order."""
        renderer = self._renderer(self.height, self.width)
        renderer.update_scene(self.data, camera=self._camera_id)
        # cvtColor swaps channels in ~0.03 ms at 640x480; a numpy [..., ::-1] copy takes ~1.3 ms.
        return cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR)

    def ball_mask(self):
        """Ground truth: the ball's visible pixels in the robot camera, ``(H, W)`` uint8 of 0/255."""
        renderer = self._renderer(self.height, self.width)
        renderer.enable_segmentation_rendering()
        try:
            renderer.update_scene(self.data, camera=self._camera_id)
            ids = renderer.render()
        finally:
            renderer.disable_segmentation_rendering()
        hit = (ids[:, :, 0] == self.ball_geom_id) & (ids[:, :, 1] == int(mujoco.mjtObj.mjOBJ_GEOM))
        return hit.astype(np.uint8) * 255

    def render_top(self, size=320):
        """A top-down view of the whole arena, ``(size, size, 3)`` uint8 BGR."""
        integer("size", size, minimum=16, maximum=640)
        renderer = self._renderer(int(size), int(size))
        renderer.update_scene(self.data, camera=_TOP_CAMERA)
        return cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR)

    def render_depth(self, noise=0.0, dropout=0.0, seed=None, min_range=0.05, max_range=4.0):
        """The robot camera's depth image, ``(height, width)`` float32 in metres.

        The same camera and pixels as :meth:`render`: pixel ``(row, col)`` of both sees the same
        point. A pixel's value is its depth along the optical axis (the point's ``z`` in the
        camera's optical frame, not its distance along the ray): MuJoCo's depth rendering is
        already that. Readings follow ROS's REP 117/118 like a real depth sensor's driver: ``-inf``
        nearer than ``min_range``, ``+inf`` beyond ``max_range`` (the sky, far walls), ``NaN``
        where the sensor gave no reading (``dropout``).

        Parameters
        ----------
        noise : float
            Standard deviation of Gaussian depth noise in metres at 1 m, >= 0; it grows with the
            square of the depth, as a stereo or structured-light camera's does (0.01: 1 cm at 1 m,
            4 cm at 2 m). Default 0: exact depth.
        dropout : float
            Share of pixels without a reading (NaN), in [0, 1). Default 0.
        seed : int or None
            Seeds noise and dropout; ``None`` seeds them from the world's seed and simulated time,
            so frames differ from each other but a rerun repeats them.
        min_range, max_range : float
            Range of the sensor in metres, 0 <= min_range < max_range.
        """
        noise = real_number("noise", noise, minimum=0)
        dropout = real_number("dropout", dropout, minimum=0)
        if dropout >= 1:
            raise ValueError(f"dropout must be a share of pixels in [0, 1), got {dropout!r}")
        min_range = real_number("min_range", min_range, minimum=0)
        max_range = real_number(
            "max_range", max_range, minimum=min_range, strict=True, allow_inf=True
        )
        if seed is None:
            seed = (self.seed, round(self.data.time / self.timestep))
        elif isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an int or None, got {seed!r}")
        renderer = self._renderer(self.height, self.width)
        renderer.enable_depth_rendering()
        try:
            renderer.update_scene(self.data, camera=self._camera_id)
            depth = renderer.render().astype(np.float32)
        finally:
            renderer.disable_depth_rendering()
        if noise > 0 or dropout > 0:
            rng = np.random.default_rng(seed)
            if noise > 0:
                depth += (noise * depth**2 * rng.standard_normal(depth.shape)).astype(np.float32)
            if dropout > 0:
                depth[rng.random(depth.shape) < dropout] = np.nan
        with np.errstate(invalid="ignore"):  # NaN compares False: dropped pixels stay NaN
            depth[depth < min_range] = -np.inf
            depth[depth > max_range] = np.inf
        return depth

    # --- lifetime ----------------------------------------------------------------------------
    def close(self):
        """Free the renderers (an unclosed one prints an EGL error when Python exits)."""
        self._finalizer()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _close_all(renderers):
    for renderer in renderers.values():
        renderer.close()
    renderers.clear()
