"""Self-checks the student runs in the exercise notebooks.

Each ``check_<task>(function)`` calls the student's function on a few *public* cases (never the
grader's hidden ones) and prints what was given, what came back, and what was expected of it (its
shape, type or a property), then one verdict line. A check never raises: an exception from the
student's function, including the exercise's ``NotImplementedError``, is reported as such, and
a check returns nothing (its printout is the result).
Passing the self-checks is a good sign, not a grade: the grader's cases are different.
"""

import math

import numpy as np

from . import scenes

_PUBLIC_SCENE = {
    "size": [120, 160], "background": [110, 110, 110],
    "shapes": [{"circle": [40, 60, 18], "bgr": [30, 30, 220]},    # red, hue near 0
               {"circle": [115, 60, 18], "bgr": [60, 20, 200]},   # red, hue near 175 (other side of the wrap)
               {"rect": [70, 95, 90, 115], "bgr": [200, 80, 30]}],  # blue
}
_SPECKLED = dict(_PUBLIC_SCENE, specks=[{"count": 25, "radius": 1, "bgr": [30, 30, 220], "seed": 1},
                                        {"count": 6, "radius": 1, "bgr": [110, 110, 110], "seed": 2,
                                         "region": [30, 50, 50, 70]}])


def _describe(value):
    if isinstance(value, np.ndarray):
        values = np.unique(value)
        shown = "{" + ", ".join(str(v) for v in values[:4]) + (", ..." if len(values) > 4 else "") + "}"
        return f"array shape {value.shape}, dtype {value.dtype}, values {shown}"
    if isinstance(value, float):
        return f"float {value:.6g}"
    if isinstance(value, tuple):
        return "tuple (" + ", ".join(_describe(v) if isinstance(v, float) else repr(v) for v in value) + ")"
    text = repr(value)
    return f"{type(value).__name__} {text[:80]}"


def _run(title, given, function, args, checks):
    """Call ``function(*args)`` and print the report: given, returned, each expectation, a verdict.

    Returns nothing, like the public checks: the printout is the result.
    """
    print(f"{title}\n  given:    {given}")
    try:
        value = function(*args)
    except NotImplementedError:
        print("  returned: nothing yet - the function raises NotImplementedError (write it above)\n  ✗ not done")
        return
    except Exception as error:  # report it, whatever it is: this is the student's own check
        print(f"  returned: raised {type(error).__name__}: {error}\n  ✗ fix the error first")
        return
    print(f"  returned: {_describe(value)}")
    ok = True
    for expectation, test in checks:
        try:
            held = bool(test(value))
        except Exception:
            held = False
        ok &= held
        print(f"  expected: {expectation:<58} {'ok' if held else 'NO'}")
    print("  ✓ passes the self-check" if ok else "  ✗ not yet")


def _is_mask(value, shape):
    return (isinstance(value, np.ndarray) and value.shape == shape and value.dtype == np.uint8
            and set(np.unique(value).tolist()) <= {0, 255})


def check_bgr_to_hsv(bgr_to_hsv):
    """Self-check for ``bgr_to_hsv(b, g, r) -> (h, s, v)`` in OpenCV's 8-bit units."""
    _run("bgr_to_hsv on pure green", "b=0, g=255, r=0", bgr_to_hsv, (0, 255, 0), [
        ("a tuple of 3 numbers", lambda v: len(v) == 3),
        ("hue 60 (120 degrees halved), s 255, v 255", lambda v: tuple(round(x) for x in v) == (60, 255, 255)),
    ])
    _run("bgr_to_hsv on a crimson just past the wrap-around", "b=60, g=20, r=200", bgr_to_hsv, (60, 20, 200), [
        ("hue in 0..179 and close to 179, not negative", lambda v: 170 <= v[0] <= 179),
        ("v = max(b, g, r) = 200", lambda v: round(v[2]) == 200),
    ])
    _run("bgr_to_hsv on grey", "b=g=r=128", bgr_to_hsv, (128, 128, 128), [
        ("saturation 0 (no colour) and v 128", lambda v: round(v[1]) == 0 and round(v[2]) == 128),
    ])


def check_red_mask(red_mask):
    """Self-check for ``red_mask(bgr) -> (H, W) uint8`` of 0/255."""
    from q1course import vision

    image = scenes.draw(_PUBLIC_SCENE)
    _run("red_mask on a public scene", "160x120 BGR image: red disc (40, 60), crimson disc (115, 60), blue square",
                red_mask, (image,), [
                    ("(120, 160) uint8 mask of only 0 and 255", lambda m: _is_mask(m, (120, 160))),
                    ("255 at the red disc's centre", lambda m: m[60, 40] == 255),
                    ("255 at the crimson disc's centre (wrap-around)", lambda m: m[60, 115] == 255),
                    ("0 on the blue square and the grey floor", lambda m: m[105, 80] == 0 and m[5, 5] == 0),
                    ("same pixels as q1course.vision.hsv_mask here", lambda m: np.array_equal(m, vision.hsv_mask(image))),
                ])


def check_clean(clean):
    """Self-check for ``clean(mask) -> mask`` (open, then close, 5x5)."""
    from q1course import vision

    mask = vision.hsv_mask(scenes.draw(_SPECKLED))
    _run("clean on the public scene's speckled red mask", "(120, 160) mask: two discs, 25 specks, 6 holes",
                clean, (mask,), [
                    ("(120, 160) uint8 mask of only 0 and 255", lambda m: _is_mask(m, (120, 160))),
                    ("fewer set pixels outside the discs than before", lambda m: m[:, :20].sum() < mask[:, :20].sum()
                     or mask[:, :20].sum() == 0),
                    ("the discs' centres still set", lambda m: m[60, 40] == 255 and m[60, 115] == 255),
                    ("same pixels as q1course.vision.clean_mask here", lambda m: np.array_equal(m, vision.clean_mask(mask))),
                ])


def _pair(value):
    return isinstance(value, (tuple, list)) and len(value) == 2 and all(
        isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v) for v in value)


def check_moments_centroid(moments_centroid):
    """Self-check for ``moments_centroid(mask) -> (x, y)`` or None."""
    mask = np.zeros((60, 80), np.uint8)
    mask[10:20, 30:50] = 255  # a 20 x 10 rectangle: centre (39.5, 14.5)
    _run("moments_centroid on a rectangle", "(60, 80) mask, columns 30..49 and rows 10..19 set",
              moments_centroid, (mask,), [
                  ("a pair (x, y) of numbers", _pair),
                  ("the rectangle's centre (39.5, 14.5) within 0.01 px",
                   lambda v: abs(v[0] - 39.5) < 0.01 and abs(v[1] - 14.5) < 0.01),
              ])
    _run("moments_centroid on an empty mask", "(60, 80) mask of zeros", moments_centroid,
               (np.zeros((60, 80), np.uint8),), [("None (m00 is 0: there is no centroid)", lambda v: v is None)])


def check_largest_blob_centroid(largest_blob_centroid):
    """Self-check for ``largest_blob_centroid(mask) -> (cx, cy)`` or None."""
    mask = np.zeros((60, 80), np.uint8)
    mask[5:15, 5:15] = 255     # small square
    mask[30:50, 40:70] = 255   # large rectangle, centre (54.5, 39.5)
    _run("largest_blob_centroid on two blobs", "(60, 80) mask: a 10x10 square and a 30x20 rectangle",
              largest_blob_centroid, (mask,), [
                  ("a pair (cx, cy) of numbers", _pair),
                  ("the rectangle's centre, not the square's (within 1 px)",
                   lambda v: abs(v[0] - 54.5) <= 1 and abs(v[1] - 39.5) <= 1),
              ])
    _run("largest_blob_centroid on an empty mask", "(60, 80) mask of zeros", largest_blob_centroid,
               (np.zeros((60, 80), np.uint8),), [("None", lambda v: v is None)])


def check_detect(detect):
    """Self-check for ``detect(bgr) -> vision.Target`` or None."""
    from q1course import vision

    image = scenes.draw(_SPECKLED)
    truth = vision.find_target(image)
    _run("detect on the public speckled scene", "160x120 BGR image: two red discs of equal size, specks",
              detect, (image,), [
                  ("a vision.Target", lambda t: isinstance(t, vision.Target)),
                  ("centred on one of the discs (within 1 px of find_target's here)",
                   lambda t: abs(t.x - truth.x) <= 1 and abs(t.y - truth.y) <= 1),
                  ("area within 1 % of find_target's here", lambda t: abs(t.area - truth.area) <= 0.01 * truth.area),
              ])
    blank = np.full((120, 160, 3), 110, np.uint8)
    _run("detect on a grey image", "160x120 BGR image, no red", detect, (blank,),
               [("None (the article publishes nothing)", lambda t: t is None)])


def check_pixel_to_bearing(pixel_to_bearing):
    """Self-check for ``pixel_to_bearing(x, width, height, fovy_deg) -> radians``."""
    _run("pixel_to_bearing at the optical axis", "x=319.5, width=640, height=480, fovy_deg=48.8",
              pixel_to_bearing, (319.5, 640, 480, 48.8), [
                  ("a float", lambda v: isinstance(v, (float, np.floating))),
                  ("0 rad (on the axis)", lambda v: abs(v) < 1e-9),
              ])
    _run("pixel_to_bearing at the left edge", "x=-0.5, width=640, height=480, fovy_deg=48.8",
               pixel_to_bearing, (-0.5, 640, 480, 48.8), [
                   ("positive (left is positive, like ROS yaw)", lambda v: v > 0),
                   ("half the horizontal field of view, 0.54396 rad", lambda v: abs(v - 0.543961) < 1e-5),
               ])


def _twist_like(value):
    return all(isinstance(getattr(value, name, None), (int, float)) for name in ("linear_x", "angular_z"))


def check_article_command(article_command):
    """Self-check for ``article_command(target_x) -> controller.Twist``."""
    _run("article_command with the ball far left", "target_x=220 px (error +100 px)", article_command, (220,), [
        ("a Twist with linear_x and angular_z", _twist_like),
        ("turn left at the 1.0 rad/s limit (0.01 * 100 = 1.0)", lambda t: abs(t.angular_z - 1.0) < 1e-9),
        ("slow, 0.05 m/s (|error| >= 30 px)", lambda t: abs(t.linear_x - 0.05) < 1e-9),
    ])
    _run("article_command with the ball nearly centred", "target_x=325 px (error -5 px)", article_command, (325,), [
        ("turn right slowly: angular_z = 0.01 * -5 = -0.05 rad/s", lambda t: abs(t.angular_z + 0.05) < 1e-9),
        ("fast, 0.2 m/s (|error| < 30 px)", lambda t: abs(t.linear_x - 0.2) < 1e-9),
    ])


def _numbers(value, count):
    return (isinstance(value, (tuple, list)) and len(value) == count
            and all(isinstance(v, (int, float, np.floating)) for v in value))


def check_heading_margins(heading_margins):
    """Self-check for ``heading_margins(kp, fx, delay) -> (pm_deg, crossover_rad_s, gain_margin)``."""
    k, tau = 0.01 * 529.08, 0.05
    _run("heading_margins of the article's gain at 50 ms", "kp=0.01 rad/s/px, fx=529.08 px, delay=0.05 s",
         heading_margins, (0.01, 529.08, 0.05), [
             ("a tuple of 3 numbers", lambda v: _numbers(v, 3)),
             (f"crossover = K = kp * fx = {k:.3f} rad/s (within 1 %)", lambda v: abs(v[1] - k) < 0.01 * k),
             (f"phase margin = 90 - K*tau*180/pi = {90 - math.degrees(k * tau):.2f} deg (within 0.5)",
              lambda v: abs(v[0] - (90 - math.degrees(k * tau))) < 0.5),
             (f"gain margin = pi / (2*K*tau) = {math.pi / (2 * k * tau):.3f} (a factor, within 1 %)",
              lambda v: abs(v[2] - math.pi / (2 * k * tau)) < 0.01 * math.pi / (2 * k * tau)),
         ])


def check_max_stable_kp(max_stable_kp):
    """Self-check for ``max_stable_kp(fx, delay) -> kp`` (rad/s per pixel)."""
    first = {}

    def remember(v):
        first["kp"] = v
        return isinstance(v, (int, float, np.floating)) and v > 0
    _run("max_stable_kp at 40 ms", "fx=529.08 px, delay=0.04 s", max_stable_kp, (529.08, 0.04), [
        ("a positive float (rad/s per pixel)", remember),
        ("above the article's kp = 0.01 (it is stable at 40 ms)", lambda v: v > 0.01),
    ])
    _run("max_stable_kp at twice the latency", "fx=529.08 px, delay=0.08 s", max_stable_kp, (529.08, 0.08), [
        ("half the limit at 40 ms (limit ~ 1 / delay)", lambda v: "kp" in first and abs(v - first["kp"] / 2) < 0.01 * v),
    ])


def check_choose_kp(choose_kp):
    """Self-check for ``choose_kp(fx, delay) -> kp`` with at least 45 degrees of phase margin."""
    fx, tau = 529.08, 0.05
    _run("choose_kp at 50 ms", "fx=529.08 px, delay=0.05 s", choose_kp, (fx, tau), [
        ("a positive float (rad/s per pixel)", lambda v: isinstance(v, (int, float, np.floating)) and v > 0),
        ("phase margin 90 - kp*fx*tau*180/pi at least 45 deg", lambda v: 90 - math.degrees(v * fx * tau) >= 45 - 0.1),
        ("below the stability limit pi / (2*fx*tau)", lambda v: v < math.pi / (2 * fx * tau)),
    ])


def check_wheel_speeds(wheel_speeds):
    """Self-check for ``wheel_speeds(linear_x, angular_z, wheel_radius, track_width) -> (left, right)``."""
    _run("wheel_speeds driving straight", "linear_x=0.1 m/s, angular_z=0, r=0.05 m, b=0.2 m", wheel_speeds,
         (0.1, 0.0, 0.05, 0.2), [("a pair (left, right) of numbers", _pair),
                                 ("both 0.1 / 0.05 = 2 rad/s", lambda v: abs(v[0] - 2) < 1e-9 and abs(v[1] - 2) < 1e-9)])
    _run("wheel_speeds turning in place to the left", "linear_x=0, angular_z=1 rad/s, r=0.05 m, b=0.2 m",
         wheel_speeds, (0.0, 1.0, 0.05, 0.2),
         [("right wheel forward, left wheel backward, same speed", lambda v: v[1] > 0 and abs(v[0] + v[1]) < 1e-9)])


def check_body_twist(body_twist):
    """Self-check for ``body_twist(left, right, wheel_radius, track_width) -> (linear_x, angular_z)``."""
    _run("body_twist with equal wheels", "left=right=2 rad/s, r=0.05 m, b=0.2 m", body_twist, (2.0, 2.0, 0.05, 0.2),
         [("a pair (linear_x, angular_z) of numbers", _pair),
          ("straight ahead at 0.1 m/s, no turn", lambda v: abs(v[0] - 0.1) < 1e-9 and abs(v[1]) < 1e-9)])
    _run("body_twist with the right wheel faster", "left=1, right=3 rad/s, r=0.05 m, b=0.2 m", body_twist,
         (1.0, 3.0, 0.05, 0.2), [("turning left (angular_z > 0)", lambda v: v[1] > 0)])


def check_stop_at_ball(controller_class, seed=1):
    """Self-check for ``StopAtBall``: one public simulated run (320 x 240 at 15 Hz, 10 s), judged by the rule."""
    from q1course import loop, sim

    from .stopping import judge

    print(f"StopAtBall in the simulator\n  given:    static scenario, seed {seed}, 320x240 camera at 15 Hz, 10 s")
    try:
        with sim.World(seed=seed, width=320, height=240) as world:
            episode = loop.follow(world, controller=controller_class(), duration=10.0, camera_hz=15)
    except NotImplementedError:
        print("  returned: nothing yet - it raises NotImplementedError (write it above)\n  ✗ not done")
        return
    except Exception as error:  # the student's own run: report whatever went wrong
        print(f"  returned: the run raised {type(error).__name__}: {error}\n  ✗ fix the error first")
        return
    problem = judge(episode, 15)
    print(f"  returned: ended {episode.distance[-1]:.2f} m from the ball (closest {episode.distance.min():.2f} m), "
          f"target lost in {episode.frames_lost} of {episode.frames} frames")
    print(f"  expected: stopped at the ball, facing it, without pushing it   {'ok' if problem is None else 'NO: ' + problem}")
    print("  ✓ passes the self-check" if problem is None else "  ✗ not yet")
