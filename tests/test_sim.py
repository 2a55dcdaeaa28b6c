"""The simulated world: a physically sensible robot, seeded scenarios, camera and ground truth."""

import math

import mujoco
import numpy as np
import pytest

from q1course import _gl, camera
from q1course.sim import ARENA_HALF_SIZE, BALL_RADIUS, PROPS, World


@pytest.fixture(scope="module")
def world():
    with World(seed=0, width=320, height=240) as w:
        yield w


def _drive(world, left, right, seconds):
    world.set_wheel_speeds(left, right)
    world.step(seconds)


def test_robot_masses_and_inertias_are_physical(world):
    m = world.model
    q1 = m.body("q1").id
    assert m.body_subtreemass[q1] == pytest.approx(0.85, abs=0.05)  # a small robot, under 1 kg
    robot_bodies = [b for b in range(m.nbody) if m.body_rootid[b] == q1]
    assert len(robot_bodies) == 3
    assert all((m.body_inertia[b] > 0).all() for b in robot_bodies)


def test_caster_is_frictionless_and_level_with_the_wheels(world):
    m = world.model
    caster = m.geom("caster")
    assert caster.condim[0] == 1 and caster.priority[0] >= 1
    caster_bottom = m.geom_pos[caster.id][2] - m.geom_size[caster.id][0]
    assert caster_bottom == pytest.approx(
        -world.wheel_radius, abs=1e-6
    )  # in the body frame (axle height)


def test_robot_rests_on_its_wheels_and_caster():
    with World(seed=0) as w:
        w.place_robot(0, 0, 0)
        w.set_wheel_speeds(0, 0)
        w.step(1.0)
        pose = w.robot_pose()
        z = w.data.body("q1").xpos[2]
        assert z == pytest.approx(w.wheel_radius, abs=1e-3)
        assert math.hypot(pose.x, pose.y) < 1e-3 and abs(pose.yaw) < 1e-3
        touching = {
            w.model.geom(int(g)).name
            for c in w.data.contact[: w.data.ncon]
            for g in (c.geom1, c.geom2)
        }
        assert {"left_wheel", "right_wheel", "caster"} <= touching


def test_driving_straight_matches_the_wheel_kinematics():
    with World(seed=0) as w:
        w.place_robot(0, 0, 0.3)
        wheel = 0.2 / w.wheel_radius  # the article's 0.2 m/s
        _drive(w, wheel, wheel, 1.0)  # accelerate
        start, t0 = w.robot_pose(), w.time
        _drive(w, wheel, wheel, 2.0)
        end = w.robot_pose()
        speed = math.hypot(end.x - start.x, end.y - start.y) / (w.time - t0)
        assert speed == pytest.approx(0.2, rel=0.03)
        assert math.atan2(end.y - start.y, end.x - start.x) == pytest.approx(0.3, abs=0.01)
        assert end.yaw == pytest.approx(0.3, abs=0.01)


def test_turning_in_place_matches_the_wheel_kinematics():
    with World(seed=0) as w:
        w.place_robot(0, 0, 0)
        wheel = 1.0 * w.track_width / 2 / w.wheel_radius  # 1 rad/s, the article's clamp
        _drive(w, -wheel, wheel, 1.0)
        start, t0 = w.robot_pose(), w.time
        _drive(w, -wheel, wheel, 0.5)
        rate = (w.robot_pose().yaw - start.yaw) / (w.time - t0)
        assert rate == pytest.approx(
            1.0, rel=0.08
        )  # tyres scrub a little when spinning on the spot
        assert math.hypot(w.robot_pose().x - start.x, w.robot_pose().y - start.y) < 0.01


def test_wheel_speeds_are_clipped_to_the_motor_range(world):
    assert world.set_wheel_speeds(100.0, -100.0) == (world.max_wheel_speed, -world.max_wheel_speed)
    with pytest.raises(ValueError, match="left wheel speed"):
        world.set_wheel_speeds(float("nan"), 0.0)
    world.set_wheel_speeds(0, 0)


def test_camera_image_is_contiguous_bgr_and_shows_the_red_ball():
    with World(seed=3, width=320, height=240) as w:
        image, mask = w.render(), w.ball_mask()
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8 and image.flags.c_contiguous
    assert mask.shape == (240, 320) and set(np.unique(mask)) <= {0, 255}
    ball = image[mask > 0].astype(int)
    assert len(ball) > 50
    blue, green, red = ball.mean(axis=0)
    assert red > 2 * green and red > 2 * blue  # channel order is BGR: red is last


def test_ball_bearing_is_the_geometric_angle_from_the_camera():
    with World(seed=0) as w:
        w.place_robot(0.0, 0.0, 0.0)
        cam = w.data.cam_xpos[w.model.camera("q1_camera").id]
        angle = math.radians(15)
        w.place_ball(cam[0] + 1.0 * math.cos(angle), cam[1] + 1.0 * math.sin(angle))
        assert w.ball_bearing() == pytest.approx(angle, abs=1e-9)
        assert w.ball_distance() == pytest.approx(math.hypot(*(w.ball_position()[:2])), abs=1e-9)


def test_intrinsics_follow_the_model_and_the_image_size():
    with World(seed=0, width=320, height=240) as w:
        assert w.intrinsics == camera.Q1_CAMERA.scaled(320, 240)
        assert w.intrinsics.fx == pytest.approx(
            120 / math.tan(math.radians(camera.Q1_FOVY_DEG) / 2)
        )


def test_same_seed_same_world_and_identical_frames():
    with World(seed=7, width=160, height=120) as a, World(seed=7, width=160, height=120) as b:
        assert a.robot_pose() == b.robot_pose()
        np.testing.assert_array_equal(a.ball_position(), b.ball_position())
        np.testing.assert_array_equal(a.render(), b.render())
        a.reset(8)
        assert a.robot_pose() != b.robot_pose()
        a.reset(7)
        assert a.robot_pose() == b.robot_pose()


@pytest.mark.parametrize("seed", range(5))
def test_static_scenario_puts_the_ball_in_view(seed):
    with World(seed=seed, scenario="static", width=160, height=120) as w:
        assert abs(w.ball_bearing()) < w.intrinsics.hfov / 2
        assert 1.0 <= w.ball_distance() <= 2.2
        assert w.ball_mask().any()
        w.step(1.0)
        assert w.ball_position()[2] == pytest.approx(BALL_RADIUS, abs=1e-3)  # resting on the floor


@pytest.mark.parametrize("seed", range(3))
def test_behind_scenario_hides_the_ball(seed):
    with World(seed=seed, scenario="behind", width=160, height=120) as w:
        assert abs(w.ball_bearing()) > math.radians(90)
        assert not w.ball_mask().any()


def test_moving_scenario_moves_the_ball_at_walking_pace_for_a_robot():
    with World(seed=2, scenario="moving", width=160, height=120) as w:
        w.step(1.0)  # the leash settles
        start = w.ball_position()
        w.step(4.0)
        travelled = np.linalg.norm(w.ball_position()[:2] - start[:2])
        assert 0.2 < travelled < 0.45  # about 0.1 m/s along a curve
        assert w.ball_position()[2] == pytest.approx(BALL_RADIUS, abs=5e-3)


def test_distractor_scenario_shows_props_without_hiding_the_ball():
    with World(seed=1, scenario="distractor") as w:
        with_props = (w.ball_mask() > 0).sum()
        image = w.render()
        for name in PROPS:
            w.hide_prop(name)  # takes effect at once, without a step
        assert (w.ball_mask() > 0).sum() == with_props
        assert not np.array_equal(w.render(), image)  # the props were in view


def test_hiding_a_prop_takes_effect_without_a_step():
    with World(seed=0, width=160, height=120) as w:
        empty = w.render()
        pose = w.robot_pose()
        ahead = (pose.x + 0.6 * math.cos(pose.yaw), pose.y + 0.6 * math.sin(pose.yaw))
        w.place_prop("orange_box", *ahead)
        assert not np.array_equal(w.render(), empty)  # in view
        w.hide_prop("orange_box")
        np.testing.assert_array_equal(w.data.geom("orange_box").xpos, [0.0, 0.0, -1.0])
        np.testing.assert_array_equal(w.render(), empty)


def _camera_from_qpos(w):
    """The camera's position and heading from the robot's joint position (qpos) alone."""
    q = w.data.qpos[w.model.joint("q1_root").qposadr[0] :][:7]
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, q[3:7])
    position = q[:3] + rotation.reshape(3, 3) @ w.model.camera("q1_camera").pos
    return position, w.robot_pose().yaw


def test_after_a_step_the_camera_sees_the_new_state():
    with World(seed=0, width=160, height=120) as w:
        w.place_robot(0.0, 0.0, 0.0)
        w.place_ball(1.0, 0.1)
        _drive(w, -3.0, 3.0, 0.5)  # turning at about 1 rad/s: one 2 ms step is 0.002 rad
        position, yaw = _camera_from_qpos(w)
        camera_id = w.model.camera("q1_camera").id
        np.testing.assert_allclose(w.data.cam_xpos[camera_id], position, atol=1e-9)
        ball = w.ball_position()
        expected = math.atan2(ball[1] - position[1], ball[0] - position[0]) - yaw
        assert w.ball_bearing() == pytest.approx(expected, abs=1e-4)  # the robot tilts by ~1e-4 rad
        # The image is the one a fresh world placed in exactly this state renders.
        with World(seed=0, width=160, height=120) as fresh:
            fresh.data.qpos[:] = w.data.qpos
            mujoco.mj_forward(fresh.model, fresh.data)
            np.testing.assert_array_equal(w.render(), fresh.render())


@pytest.mark.parametrize("seed", [2, 7, 14])  # 7 and 14: paths near the walls
def test_moving_ball_starts_where_the_seed_puts_it_and_stays_inside(seed):
    with World(seed=seed, scenario="static", width=64, height=48) as still:
        seeded = still.ball_position()
    with World(seed=seed, scenario="moving", width=64, height=48) as w:
        np.testing.assert_allclose(w.ball_position(), seeded, atol=1e-12)
        for _ in range(45):  # a whole lap: radii 0.4-0.7 m at 0.1 m/s take at most 44 s
            w.step(1.0)
            # clear of the walls
            assert np.abs(w.ball_position()[:2]).max() < ARENA_HALF_SIZE - BALL_RADIUS


def test_moving_ball_rolls_instead_of_sliding():
    with World(seed=2, scenario="moving", width=64, height=48) as w:
        w.step(1.0)
        dof = w.model.joint("ball_root").dofadr[0]
        velocity, spin = w.data.qvel[dof : dof + 3], w.data.qvel[dof + 3 : dof + 6]
        contact = velocity + np.cross(spin, [0.0, 0.0, -BALL_RADIUS])  # the point on the floor
        speed = np.linalg.norm(velocity[:2])
        assert speed > 0.05
        assert np.linalg.norm(contact[:2]) < 0.2 * speed  # rolling: the contact nearly at rest


def test_dimming_the_light_darkens_the_floor(world):
    floor = slice(world.height * 3 // 4, None)  # the lower quarter of the frame; the sky is not lit
    bright = world.render()[floor].mean()
    world.set_lighting(0.3)
    dim = world.render()[floor].mean()
    world.set_lighting(1.0)
    assert dim == pytest.approx(0.3 * bright, rel=0.25)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"scenario": "flying"}, "scenario must be one of"),
        ({"width": 0}, "width"),
        ({"height": 5000}, "height"),
    ],
)
def test_bad_world_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        World(**kwargs)


def test_bad_arguments_to_world_methods_are_named(world):
    with pytest.raises(TypeError, match="seed"):
        world.reset(seed="three")
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        world.reset(seed=-1)
    with pytest.raises(ValueError, match="duration"):
        world.step(-1)
    with pytest.raises(ValueError, match="name must be one of"):
        world.place_prop("piano", 0, 0)
    with pytest.raises(ValueError, match="scale"):
        world.set_lighting(-1)
    with pytest.raises(ValueError, match="size"):
        world.render_top(size=5000)


def test_top_view_shows_the_arena(world):
    top = world.render_top(160)
    assert top.shape == (160, 160, 3) and top.std() > 5


def test_explicit_mujoco_gl_wins(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert _gl.choose_backend() == "osmesa"


@pytest.fixture
def headless_linux(monkeypatch):
    """A Linux machine without a display on which nobody set MUJOCO_GL."""
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(_gl.sys, "platform", "linux")
    return monkeypatch


def test_headless_machine_gets_egl(headless_linux):
    headless_linux.setattr(_gl, "_loadable", lambda name: name in ("EGL", "OpenGL"))
    headless_linux.delitem(_gl.sys.modules, "mujoco")
    assert _gl.choose_backend() == "egl"


def test_mujoco_imported_too_early_gets_a_clear_error(headless_linux):
    with pytest.raises(_gl.RenderingUnavailable, match="Import q1course.sim before mujoco"):
        _gl.choose_backend()  # mujoco is in sys.modules: this test module imported it


def test_no_backend_names_the_packages_to_install(headless_linux):
    headless_linux.setenv(
        "MUJOCO_GL", ""
    )  # empty counts as unset (MuJoCo itself would pick glfw and fail)
    headless_linux.setattr(_gl, "_loadable", lambda name: False)
    headless_linux.delitem(_gl.sys.modules, "mujoco")
    with pytest.raises(
        _gl.RenderingUnavailable, match="libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
    ):
        _gl.choose_backend()


def test_egl_without_libopengl_is_not_chosen(headless_linux):
    headless_linux.setattr(_gl, "_loadable", lambda name: name == "EGL")
    headless_linux.delitem(_gl.sys.modules, "mujoco")
    with pytest.raises(_gl.RenderingUnavailable, match="libopengl0"):
        _gl.choose_backend()
