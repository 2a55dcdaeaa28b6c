"""Self-checks the student runs in the exercise notebooks.

Each ``check_<task>(function)`` calls the student's function on a few *public* cases (never the
grader's hidden ones) and prints what was given, what came back, and what was expected of it (its
type, shape, a property, or a closed form on these inputs), then one verdict line. A failed
expectation says why in the words the grader's feedback uses for the same mistake. A check never
raises: an exception from the student's function, including the exercise's
``NotImplementedError``, is reported as such, and a check returns nothing (its printout is the
result). Passing the self-checks is a good sign, not a grade: the grader's cases are different.
"""

import functools
import inspect
import linecache
import math
import types

import numpy as np

from . import scenes

_PUBLIC_SCENE = {
    "size": [120, 160],
    "background": [110, 110, 110],
    "shapes": [
        {"circle": [40, 60, 18], "bgr": [30, 30, 220]},  # red, hue near 0
        {"circle": [115, 60, 18], "bgr": [60, 20, 200]},  # red, hue near 175 (past the wrap)
        {"rect": [70, 95, 90, 115], "bgr": [200, 80, 30]},
    ],  # blue
}
_SPECKLED = dict(
    _PUBLIC_SCENE,
    specks=[
        {"count": 25, "radius": 1, "bgr": [30, 30, 220], "seed": 1},
        {"count": 6, "radius": 1, "bgr": [110, 110, 110], "seed": 2, "region": [30, 50, 50, 70]},
    ],
)
_CABLE = {  # a small ball and a thin red cable whose contour is larger until the mask is opened
    "size": [120, 160],
    "background": [110, 110, 110],
    "shapes": [
        {"circle": [115, 80, 12], "bgr": [30, 30, 220]},
        {"rect": [8, 20, 150, 23], "bgr": [30, 30, 220]},
    ],
}
_BLOBS = {"size": [120, 160], "density": 0.5, "blur": 5, "seed": 3}  # where order and size matter
_EDGE_COLOURS = (
    [[b, 0, 255] for b in range(60, 201, 10)]  # hues 173 down to 156, across range 2's lower end
    + [[0, g, 255] for g in range(80, 101, 5)]  # hues 9 to 12, across range 1's upper end
    + [[0, 0, 99], [0, 0, 100], [156, 156, 255], [155, 155, 255]]  # V and S at 99 and 100
)
_EDGES = {  # one 8 px wide strip per colour: the thresholds' edges, where an off-by-some bound shows
    "size": [20, 8 * len(_EDGE_COLOURS)],
    "background": [110, 110, 110],
    "shapes": [
        {"rect": [8 * i, 0, 8 * i + 7, 19], "bgr": bgr} for i, bgr in enumerate(_EDGE_COLOURS)
    ],
}


def _describe(value):
    if isinstance(value, np.ndarray):
        values = np.unique(value)
        shown = ", ".join(str(v) for v in values[:4]) + (", ..." if len(values) > 4 else "")
        return f"array shape {value.shape}, dtype {value.dtype}, values {{{shown}}}"
    if isinstance(value, float):
        return f"float {value:.6g}"
    if isinstance(value, tuple):
        items = (_describe(v) if isinstance(v, float) else repr(v) for v in value)
        return "tuple (" + ", ".join(items) + ")"
    text = repr(value)
    return f"{type(value).__name__} {text[:80]}"


def _run(title, given, function, args, checks):
    """Call ``function(*args)`` and print the report: given, returned, each expectation, a verdict.

    ``checks`` are ``(expectation, test)`` pairs; ``test(value)`` returns True when it holds,
    else False or the reason it does not (printed under the expectation). Returns nothing, like
    the public checks: the printout is the result.
    """
    print(f"{title}\n  given:    {given}")
    try:
        value = function(*args)
    except NotImplementedError:
        print(
            "  returned: nothing yet - the function raises NotImplementedError (write it above)"
            "\n  ✗ not done"
        )
        return
    except Exception as error:  # noqa: BLE001 - report it, whatever it is: the student's own check
        print(f"  returned: raised {type(error).__name__}: {error}\n  ✗ fix the error first")
        return
    print(f"  returned: {_describe(value)}")
    ok = True
    for expectation, test in checks:
        try:
            held = test(value)
        except Exception:  # noqa: BLE001 - an expectation that cannot be evaluated does not hold
            held = False
        reason = held if isinstance(held, str) else None
        held = reason is None and bool(held)
        ok &= held
        print(f"  expected: {expectation:<58} {'ok' if held else 'NO'}")
        if reason:
            print(f"            {reason}")
    print("  ✓ passes the self-check" if ok else "  ✗ not yet")


def _cell_of(definition):
    """The whole source of the cell (or file) defining ``definition``, or None if there is none."""
    try:
        filename = inspect.getsourcefile(definition)
    except TypeError:
        return None
    lines = linecache.getlines(filename) if filename else []
    return "".join(lines) or None


def _forbidden_uses(function):
    """What the grader's lint finds in ``function``: ``(its own classes involved, paths)``.

    The lint (:mod:`.static`) reads source as it reads a notebook: the cells that define
    ``function`` and the notebook's other functions (whole cells, so a class beside them comes
    too), with one import line for every module and imported name of the notebook's globals.
    Without the function's source there is nothing to read, and nothing is said.
    """
    import nbformat

    from . import static
    from .tasks import LESSONS, tasks_of

    name = getattr(function, "__name__", "")
    forbidden = next(
        (t.forbidden for lesson in sorted(LESSONS) for t in tasks_of(lesson) if t.function == name),
        (),
    )
    own = _cell_of(function)
    if not forbidden or own is None:
        return [], []
    cells, imports = {own}, []
    for other, value in function.__globals__.items():
        if other.startswith("__") or value is function:
            continue
        if isinstance(value, types.ModuleType):
            imports.append(f"import {value.__name__} as {other}")
            continue
        module, qualname = getattr(value, "__module__", None), getattr(value, "__qualname__", "")
        if not callable(value) or not module or not qualname.isidentifier():
            continue
        if module == function.__module__:  # the notebook's own definition: read its cell
            cell = _cell_of(value) if isinstance(value, types.FunctionType) else None
            cells.update([cell] if cell else [])
        else:
            imports.append(f"from {module} import {qualname} as {other}")
    notebook = nbformat.v4.new_notebook()
    notebook.cells = [nbformat.v4.new_code_cell(c) for c in ["\n".join(imports), *sorted(cells)]]
    report = static.analyse(notebook)
    used = static.uses_of(name, forbidden, report)
    return (static.classes_using(name, forbidden, report) if used else []), used


def _linted(check):
    """Run ``check``, then warn if the grader's lint would give the checked function no points."""

    @functools.wraps(check)
    def run(function, *args, **kwargs):
        check(function, *args, **kwargs)
        try:
            owners, used = _forbidden_uses(function)
        except Exception:  # noqa: BLE001 - the warning is a courtesy: never break the check
            owners, used = [], []
        if used:
            subject = ", ".join(f"`{n}`" for n in owners) or f"`{function.__name__}`"
            print(
                f"  ⚠ the grader will not count this: {subject} {'uses' if owners else 'calls'} "
                f"{', '.join(used)}, which is what it should implement (a call through your own "
                "functions counts)"
            )

    return run


def _is_mask(value, shape):
    return (
        isinstance(value, np.ndarray)
        and value.shape == shape
        and value.dtype == np.uint8
        and set(np.unique(value).tolist()) <= {0, 255}
    )


def _same_mask(expected):
    """A test: True if the mask equals ``expected``, else the grader's words for the difference."""

    def test(mask):
        wrong = int(np.count_nonzero(mask != expected))
        return (
            True if wrong == 0 else f"{wrong} of {mask.size} pixels differ from the reference mask"
        )

    return test


def _ints(value):
    return len(value) == 3 and all(
        isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in value
    )


def _like_opencv(b, g, r):
    """A test: True if (h, s, v) is OpenCV's HSV of the pixel within one level (as the grader)."""
    import cv2

    expected = cv2.cvtColor(np.array([[[b, g, r]]], np.uint8), cv2.COLOR_BGR2HSV)[0, 0].tolist()

    def test(value):
        h, s, v = value
        hue_gap = min(abs(h - expected[0]), 180 - abs(h - expected[0]))
        if hue_gap <= 1 and abs(s - expected[1]) <= 1 and abs(v - expected[2]) <= 1:
            return True
        return "differs from OpenCV's HSV by more than one level"

    return test


@_linted
def check_bgr_to_hsv(bgr_to_hsv):
    """Self-check for ``bgr_to_hsv(b, g, r) -> (h, s, v)`` in OpenCV's 8-bit units."""
    _run(
        "bgr_to_hsv on pure green",
        "b=0, g=255, r=0",
        bgr_to_hsv,
        (0, 255, 0),
        [
            ("a tuple of 3 numbers", lambda v: len(v) == 3),
            ("(h, s, v) are ints, like OpenCV's 8-bit HSV", _ints),
            (
                "green's hue: between yellow's and cyan's, in halved degrees",
                lambda v: 30 < v[0] < 90,
            ),
            ("s and v at full scale for a pure colour", lambda v: v[1] == v[2] == 255),
            ("the same as OpenCV's cv2.cvtColor here (within one level)", _like_opencv(0, 255, 0)),
        ],
    )
    _run(
        "bgr_to_hsv on a crimson past the wrap-around",
        "b=80, g=30, r=220",
        bgr_to_hsv,
        (80, 30, 220),
        [
            ("(h, s, v) are ints, like OpenCV's 8-bit HSV", _ints),
            ("hue in 0..179 and close to 179, not negative", lambda v: 165 <= v[0] <= 179),
            (
                "the same as OpenCV's cv2.cvtColor here (within one level)",
                _like_opencv(80, 30, 220),
            ),
        ],
    )
    _run(
        "bgr_to_hsv on a red with a trace of blue",
        "b=1, g=0, r=255",
        bgr_to_hsv,
        (1, 0, 255),
        [
            (
                "hue inside OpenCV's 0..179 (a halved angle of 180 is 0)",
                lambda v: 0 <= v[0] <= 179 or f"hue {v[0]:g} is outside OpenCV's 0..179",
            ),
            ("hue at the wrap-around: 179 or 0", lambda v: v[0] in (179, 0)),
        ],
    )
    _run(
        "bgr_to_hsv on grey",
        "b=g=r=128",
        bgr_to_hsv,
        (128, 128, 128),
        [
            ("saturation 0 (no colour)", lambda v: v[1] == 0),
            (
                "the same as OpenCV's cv2.cvtColor here (within one level)",
                _like_opencv(128, 128, 128),
            ),
        ],
    )


@_linted
def check_red_mask(red_mask):
    """Self-check for ``red_mask(bgr) -> (H, W) uint8`` of 0/255."""
    from q1course import vision

    image = scenes.draw(_PUBLIC_SCENE)
    _run(
        "red_mask on a public scene",
        "160x120 BGR image: red disc (40, 60), crimson disc (115, 60), blue square",
        red_mask,
        (image,),
        [
            ("(120, 160) uint8 mask of only 0 and 255", lambda m: _is_mask(m, (120, 160))),
            ("255 at the red disc's centre", lambda m: m[60, 40] == 255),
            ("255 at the crimson disc's centre (wrap-around)", lambda m: m[60, 115] == 255),
            ("0 on the blue square and the grey floor", lambda m: m[105, 80] == 0 and m[5, 5] == 0),
            ("same pixels as q1course.vision.hsv_mask here", _same_mask(vision.hsv_mask(image))),
        ],
    )
    edges = scenes.draw(_EDGES)
    _run(
        "red_mask on the thresholds' edges",
        f"{_EDGES['size'][1]}x20 BGR image: {len(_EDGE_COLOURS)} strips, hues 156..173 and 9..12, "
        "S and V at 99 and 100",
        red_mask,
        (edges,),
        [
            (
                f"{edges.shape[:2]} uint8 mask of only 0 and 255",
                lambda m: _is_mask(m, edges.shape[:2]),
            ),
            (
                "same pixels as q1course.vision.hsv_mask here (inRange bounds are inclusive)",
                _same_mask(vision.hsv_mask(edges)),
            ),
        ],
    )


@_linted
def check_clean(clean):
    """Self-check for ``clean(mask) -> mask`` (open, then close, 5x5)."""
    from q1course import vision

    mask = vision.hsv_mask(scenes.draw(_SPECKLED))
    _run(
        "clean on the public scene's speckled red mask",
        "(120, 160) mask: two discs, 25 specks, 6 holes",
        clean,
        (mask,),
        [
            ("(120, 160) uint8 mask of only 0 and 255", lambda m: _is_mask(m, (120, 160))),
            (
                "fewer set pixels outside the discs than before",
                lambda m: m[:, :20].sum() < mask[:, :20].sum() or mask[:, :20].sum() == 0,
            ),
            ("the discs' centres still set", lambda m: m[60, 40] == 255 and m[60, 115] == 255),
            ("same pixels as q1course.vision.clean_mask here", _same_mask(vision.clean_mask(mask))),
        ],
    )
    blobs = scenes.random_mask(_BLOBS)
    _run(
        "clean on seeded random blobs",
        "(120, 160) mask, half of it set in blobs of all sizes",
        clean,
        (blobs,),
        [
            ("(120, 160) uint8 mask of only 0 and 255", lambda m: _is_mask(m, (120, 160))),
            (
                "same pixels as q1course.vision.clean_mask here (order and kernel size show here)",
                _same_mask(vision.clean_mask(blobs)),
            ),
        ],
    )


def _pair(value):
    return (
        isinstance(value, (tuple, list))
        and len(value) == 2
        and all(
            isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v) for v in value
        )
    )


def _near(point, tolerance, what="(x, y)"):
    """A test: True if a pair is within ``tolerance`` px of ``point`` per axis, else why not."""

    def test(value):
        if all(abs(v - p) <= tolerance for v, p in zip(value, point)):
            return True
        return f"off by more than {tolerance:g} px in at least one coordinate of {what}"

    return test


@_linted
def check_moments_centroid(moments_centroid):
    """Self-check for ``moments_centroid(mask) -> (x, y)`` or None."""
    mask = np.zeros((60, 80), np.uint8)
    mask[10:20, 30:50] = 255  # a 20 x 10 rectangle: centre (39.5, 14.5)
    _run(
        "moments_centroid on a rectangle",
        "(60, 80) mask, columns 30..49 and rows 10..19 set",
        moments_centroid,
        (mask,),
        [
            ("a pair (x, y) of numbers", _pair),
            ("the rectangle's centre (39.5, 14.5) within 0.01 px", _near((39.5, 14.5), 0.01)),
        ],
    )
    _run(
        "moments_centroid on an empty mask",
        "(60, 80) mask of zeros",
        moments_centroid,
        (np.zeros((60, 80), np.uint8),),
        [("None (m00 is 0: there is no centroid)", lambda v: v is None)],
    )


@_linted
def check_largest_blob_centroid(largest_blob_centroid):
    """Self-check for ``largest_blob_centroid(mask) -> (cx, cy)`` or None."""
    below = np.zeros((60, 80), np.uint8)
    below[5:15, 5:15] = 255  # small square
    below[30:50, 40:70] = 255  # large rectangle, centre (54.5, 39.5)
    above = np.zeros((60, 80), np.uint8)
    above[5:25, 10:40] = 255  # large rectangle, centre (24.5, 14.5)
    above[40:50, 55:65] = 255  # small square
    for mask, given, centre in [
        (below, "a 10x10 square, then a 30x20 rectangle below it", (54.5, 39.5)),
        (above, "a 30x20 rectangle, then a 10x10 square below it", (24.5, 14.5)),
    ]:
        _run(
            "largest_blob_centroid on two blobs",
            f"(60, 80) mask: {given}",
            largest_blob_centroid,
            (mask,),
            [
                ("a pair (cx, cy) of numbers", _pair),
                (
                    "the rectangle's centre, not the square's (within 1 px)",
                    _near(centre, 1.0, "(cx, cy)"),
                ),
            ],
        )
    _run(
        "largest_blob_centroid on an empty mask",
        "(60, 80) mask of zeros",
        largest_blob_centroid,
        (np.zeros((60, 80), np.uint8),),
        [("None", lambda v: v is None)],
    )
    line = np.zeros((60, 80), np.uint8)
    line[20, 10:50] = 255  # one pixel high: its contour encloses no area, so its m00 is 0
    _run(
        "largest_blob_centroid on a one-pixel-high line",
        "(60, 80) mask: row 20, columns 10..49 set",
        largest_blob_centroid,
        (line,),
        [
            ("None: a contour of zero area has no centroid (m00 is 0)", lambda v: v is None),
        ],
    )


def _matches(truth):
    """A test: True if a Target is within 1 px and 1 % of ``truth``'s, else the grader's words."""

    def test(target):
        if abs(target.x - truth.x) > 1 or abs(target.y - truth.y) > 1:
            return "centroid off by more than 1 px in at least one coordinate"
        if abs(target.area - truth.area) > 0.01 * truth.area + 1:
            return "area differs from the blob's contour area by more than 1 %"
        return True

    return test


@_linted
def check_detect(detect):
    """Self-check for ``detect(bgr) -> vision.Target`` or None."""
    from q1course import vision

    for spec, given in [
        (_SPECKLED, "two red discs of equal size, specks"),
        (_CABLE, "a small red ball and a thin red cable"),
    ]:
        image = scenes.draw(spec)
        _run(
            "detect on a public scene",
            f"160x120 BGR image: {given}",
            detect,
            (image,),
            [
                ("a vision.Target", lambda t: isinstance(t, vision.Target)),
                (
                    "centroid within 1 px, area within 1 % of find_target's here",
                    _matches(vision.find_target(image)),
                ),
            ],
        )
    blank = np.full((120, 160, 3), 110, np.uint8)
    _run(
        "detect on a grey image",
        "160x120 BGR image, no red",
        detect,
        (blank,),
        [("None (the article publishes nothing)", lambda t: t is None)],
    )


_HALF_FOV_640 = math.atan(320 / (240 / math.tan(math.radians(48.8) / 2)))
"""Half the horizontal field of view (rad) of a 640 x 480 camera with fovy 48.8 degrees."""


@_linted
def check_pixel_to_bearing(pixel_to_bearing):
    """Self-check for ``pixel_to_bearing(x, width, height, fovy_deg) -> radians``."""
    _run(
        "pixel_to_bearing at the optical axis",
        "x=319.5, width=640, height=480, fovy_deg=48.8",
        pixel_to_bearing,
        (319.5, 640, 480, 48.8),
        [
            ("a float", lambda v: isinstance(v, (float, np.floating))),
            ("0 rad (on the axis)", lambda v: abs(v) < 1e-9),
        ],
    )
    _run(
        "pixel_to_bearing at the left edge",
        "x=-0.5, width=640, height=480, fovy_deg=48.8",
        pixel_to_bearing,
        (-0.5, 640, 480, 48.8),
        [
            ("positive (left is positive, like ROS yaw)", lambda v: v > 0),
            ("more than fovy/2 (the image is wider than tall)", lambda v: v > math.radians(24.4)),
            (
                "half the horizontal field of view (within 1e-6 rad of the closed form)",
                lambda v: abs(v - _HALF_FOV_640) < 1e-6 or "angle is off by more than 1e-6 rad",
            ),
        ],
    )

    def right_edge_mirrors_left(v):
        left = pixel_to_bearing(-0.5, 640, 480, 48.8)
        return abs(v + left) < 1e-9 or "not the left edge's angle with the sign flipped"

    _run(
        "pixel_to_bearing at the right edge",
        "x=639.5, width=640, height=480, fovy_deg=48.8",
        pixel_to_bearing,
        (639.5, 640, 480, 48.8),
        [
            ("negative (right of centre)", lambda v: v < 0),
            ("the left edge's angle with the sign flipped (symmetric)", right_edge_mirrors_left),
        ],
    )


def _twist_like(value):
    return all(
        isinstance(getattr(value, name, None), (int, float)) for name in ("linear_x", "angular_z")
    )


def _angular(expected):
    return lambda t: (
        abs(t.angular_z - expected) < 1e-9 or "angular_z is not the article's clamped kp * error"
    )


def _linear(expected):
    return lambda t: (
        abs(t.linear_x - expected) < 1e-9 or "linear_x is not the article's speed for this error"
    )


@_linted
def check_article_command(article_command):
    """Self-check for ``article_command(target_x) -> controller.Twist``."""
    _run(
        "article_command with the ball far left",
        "target_x=70 px (error +250 px)",
        article_command,
        (70,),
        [
            ("a Twist with linear_x and angular_z", _twist_like),
            ("turn left at the 1.0 rad/s limit (0.01 * 250 clamped)", _angular(1.0)),
            ("slow, 0.05 m/s (|error| >= 30 px)", _linear(0.05)),
        ],
    )
    _run(
        "article_command with the ball far right",
        "target_x=600 px (error -280 px)",
        article_command,
        (600,),
        [("turn right at the -1.0 rad/s limit", _angular(-1.0))],
    )
    _run(
        "article_command with the ball nearly centred",
        "target_x=325 px (error -5 px)",
        article_command,
        (325,),
        [
            ("turn right slowly: angular_z = 0.01 * -5 = -0.05 rad/s", _angular(-0.05)),
            ("fast, 0.2 m/s (|error| < 30 px)", _linear(0.2)),
        ],
    )
    _run(
        "article_command on the speed switch",
        "target_x=290 px (error exactly +30 px)",
        article_command,
        (290,),
        [("slow, 0.05 m/s: 30 px is not < 30 px", _linear(0.05))],
    )


def _numbers(value, count):
    return (
        isinstance(value, (tuple, list))
        and len(value) == count
        and all(isinstance(v, (int, float, np.floating)) for v in value)
    )


@_linted
def check_heading_margins(heading_margins):
    """Self-check for ``heading_margins(kp, fx, delay) -> (pm_deg, crossover_rad_s, gm)``."""
    k, tau = 0.01 * 529.08, 0.05
    pm, gm = 90 - math.degrees(k * tau), math.pi / (2 * k * tau)  # the closed forms, not printed
    _run(
        "heading_margins of the article's gain at 50 ms",
        "kp=0.01 rad/s/px, fx=529.08 px, delay=0.05 s",
        heading_margins,
        (0.01, 529.08, 0.05),
        [
            ("a tuple of 3 numbers", lambda v: _numbers(v, 3)),
            (
                "crossover at the loop gain K = kp * fx (within 1 %)",
                lambda v: abs(v[1] - k) < 0.01 * k or "crossover frequency off by more than 1 %",
            ),
            (
                "phase margin in degrees, within 0.5 of the closed form",
                lambda v: abs(v[0] - pm) < 0.5 or "phase margin off by more than 0.5 degree",
            ),
            (
                "gain margin a factor above 1 (stable), within 1 % of the closed form",
                lambda v: (
                    abs(v[2] - gm) < 0.01 * gm
                    or "gain margin off by more than 1 % (a factor, not dB)"
                ),
            ),
        ],
    )

    def halved_gain_margin(v):
        first = heading_margins(0.01, 529.08, 0.05)[2]
        return abs(v[2] - first / 2) < 0.01 * first / 2 or "gain margin off by more than 1 %"

    _run(
        "heading_margins of the same gain at twice the latency",
        "kp=0.01 rad/s/px, fx=529.08 px, delay=0.1 s",
        heading_margins,
        (0.01, 529.08, 0.1),
        [
            ("the same crossover as at 50 ms (within 1 %)", lambda v: abs(v[1] - k) < 0.01 * k),
            ("less phase margin than at 50 ms", lambda v: v[0] < pm - 1),
            ("half the gain margin at 50 ms (within 1 %)", halved_gain_margin),
        ],
    )


def _gain(value):
    return isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0


@_linted
def check_max_stable_kp(max_stable_kp):
    """Self-check for ``max_stable_kp(fx, delay) -> kp`` (rad/s per pixel)."""
    for fx, tau in [(529.08, 0.04), (264.54, 0.08)]:
        limit = math.pi / (2 * fx * tau)  # the closed form, not printed
        _run(
            f"max_stable_kp at {tau * 1000:.0f} ms",
            f"fx={fx} px, delay={tau} s",
            max_stable_kp,
            (fx, tau),
            [
                ("a positive finite gain in rad/s per pixel (float)", _gain),
                (
                    "larger than the article's 0.01 at this short latency",
                    lambda v: v > 0.01,
                ),
                (
                    "within 1 % of the closed-form limit (gain margin 1)",
                    lambda v, limit=limit: abs(v - limit) < 0.01 * limit or "off by more than 1 %",
                ),
            ],
        )

    def halves(v):
        first = max_stable_kp(529.08, 0.04)
        return abs(v - first / 2) < 0.01 * first / 2 or "off by more than 1 %"

    _run(
        "max_stable_kp at twice the latency",
        "fx=529.08 px, delay=0.08 s",
        max_stable_kp,
        (529.08, 0.08),
        [("half the limit at 40 ms (within 1 %)", halves)],
    )


def _fastest_within_2_percent(fastest, margin):
    """A test: True if a gain is within 2 % of ``fastest``, else which way it is off."""

    def test(kp):
        if kp < 0.98 * fastest:
            return f"a faster gain still keeps {margin:g} degrees (more than 2 % higher)"
        if kp > 1.02 * fastest:
            return f"this gain leaves less than {margin:g} degrees of phase margin"
        return True

    return test


@_linted
def check_choose_kp(choose_kp, min_phase_margin_deg=60.0):
    """Self-check for ``choose_kp(fx, delay, min_phase_margin_deg=60.0) -> kp``.

    The fastest gain with the default 60 degrees of margin, then with another margin passed.
    """
    runs = [(529.08, 0.05, None), (264.54, 0.12, None), (529.08, 0.1, 45.0), (400.0, 0.08, 70.0)]
    for fx, tau, asked in runs:
        margin = min_phase_margin_deg if asked is None else asked
        fastest = math.radians(90 - margin) / (fx * tau)  # the closed form, not printed
        given = f"fx={fx} px, delay={tau} s"
        if asked is None:
            title, args, call = f"choose_kp at {tau * 1000:.0f} ms", (fx, tau), choose_kp
        else:
            title, args = f"choose_kp at {tau * 1000:.0f} ms asked for {asked:g} degrees", (fx, tau)
            given += f", min_phase_margin_deg={asked:g}"

            def call(fx, tau, asked=asked):
                return choose_kp(fx, tau, min_phase_margin_deg=asked)

        _run(
            title,
            given,
            call,
            args,
            [
                ("a positive finite gain in rad/s per pixel (float)", _gain),
                (
                    f"phase margin 90 - kp*fx*tau*180/pi at least {margin:g} deg",
                    lambda v, fx=fx, tau=tau, margin=margin: (
                        90 - math.degrees(v * fx * tau) >= margin - 0.1
                        or f"this gain leaves less than {margin:g} degrees of phase margin"
                    ),
                ),
                (
                    f"the fastest gain that keeps {margin:g} deg (within 2 %)",
                    _fastest_within_2_percent(fastest, margin),
                ),
            ],
        )


def _kinematics(expected):
    return lambda v: (
        all(abs(a - b) < 1e-9 for a, b in zip(v, expected))
        or "differs from the kinematics by more than 1e-9"
    )


@_linted
def check_wheel_speeds(wheel_speeds):
    """Self-check for ``wheel_speeds(linear_x, angular_z, r, b) -> (left, right)`` in rad/s."""
    _run(
        "wheel_speeds driving straight",
        "linear_x=0.1 m/s, angular_z=0, r=0.05 m, b=0.2 m",
        wheel_speeds,
        (0.1, 0.0, 0.05, 0.2),
        [
            ("a pair (left, right) of numbers", _pair),
            ("both 0.1 / 0.05 = 2 rad/s", _kinematics((2.0, 2.0))),
        ],
    )
    _run(
        "wheel_speeds turning in place to the left",
        "linear_x=0, angular_z=1 rad/s, r=0.05 m, b=0.2 m",
        wheel_speeds,
        (0.0, 1.0, 0.05, 0.2),
        [
            ("right wheel forward, left wheel backward", lambda v: v[1] > 0 > v[0]),
            ("each wheel's rim covers w * b/2 = 0.1 m/s: 2 rad/s", _kinematics((-2.0, 2.0))),
        ],
    )


@_linted
def check_body_twist(body_twist):
    """Self-check for ``body_twist(left, right, r, b) -> (linear_x, angular_z)`` (m/s, rad/s)."""
    _run(
        "body_twist with equal wheels",
        "left=right=2 rad/s, r=0.05 m, b=0.2 m",
        body_twist,
        (2.0, 2.0, 0.05, 0.2),
        [
            ("a pair (linear_x, angular_z) of numbers", _pair),
            ("straight ahead at 0.1 m/s, no turn", _kinematics((0.1, 0.0))),
        ],
    )
    _run(
        "body_twist with the right wheel faster",
        "left=1, right=3 rad/s, r=0.05 m, b=0.2 m",
        body_twist,
        (1.0, 3.0, 0.05, 0.2),
        [
            ("turning left (angular_z > 0)", lambda v: v[1] > 0),
            ("rims differ by 0.1 m/s across b = 0.2 m: 0.5 rad/s", _kinematics((0.1, 0.5))),
        ],
    )


_PUBLIC_STARTS = (("static", 1), ("distractor", 1), ("behind", 1))
"""The self-check's starts: the ball ahead, ahead among distractors, and behind (search first)."""
_CAMERA_HZ = 15
_DURATION_S = {"behind": 15.0}
"""Seconds per run: 10 with the ball in view at the start, longer when it must be found first."""


@_linted
def check_stop_at_ball(controller_class, starts=_PUBLIC_STARTS):
    """Self-check for ``StopAtBall``: public simulated runs at 320 x 240, 15 Hz, judged by the rule.

    One run per start of ``starts`` ((scenario, seed) pairs), judged by :func:`.stopping.judge`.
    """
    from q1course import loop, sim

    from .stopping import judge

    for scenario, seed in starts:
        duration = _DURATION_S.get(scenario, 10.0)
        print(
            f"StopAtBall in the simulator\n  given:    {scenario} start, seed {seed}, "
            f"320x240 camera at {_CAMERA_HZ} Hz, {duration:g} s"
        )
        try:
            with sim.World(seed=seed, scenario=scenario, width=320, height=240) as world:
                episode = loop.follow(
                    world, controller=controller_class(), duration=duration, camera_hz=_CAMERA_HZ
                )
        except NotImplementedError:
            print(
                "  returned: nothing yet - it raises NotImplementedError (write it above)\n"
                "  ✗ not done"
            )
            return
        except Exception as error:  # noqa: BLE001 - the student's own run: report what went wrong
            print(
                f"  returned: the run raised {type(error).__name__}: {error}\n"
                "  ✗ fix the error first"
            )
            return
        problem = judge(episode, _CAMERA_HZ)
        print(
            f"  returned: ended {episode.distance[-1]:.2f} m from the ball (closest "
            f"{episode.distance.min():.2f} m), target lost in {episode.frames_lost} of "
            f"{episode.frames} frames"
        )
        verdict = "ok" if problem is None else "NO: " + problem
        print(f"  expected: stopped at the ball, facing it, without pushing it   {verdict}")
        print("  ✓ passes the self-check" if problem is None else "  ✗ not yet")
