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
    """Call ``function(*args)``, print the report, return True if every check held."""
    print(f"{title}\n  given:    {given}")
    try:
        value = function(*args)
    except NotImplementedError:
        print("  returned: nothing yet - the function raises NotImplementedError (write it above)\n  ✗ not done")
        return False
    except Exception as error:  # report it, whatever it is: this is the student's own check
        print(f"  returned: raised {type(error).__name__}: {error}\n  ✗ fix the error first")
        return False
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
