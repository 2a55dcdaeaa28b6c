"""Deliberate mistakes, one or more per graded task, that the self-checks and the grader must catch.

Each mistake is the solution's function (or class) with one thing wrong, as a student might write
it. ``tests/test_selfcheck.py`` runs each through its self-check, ``tests/test_grading_cases.py``
grades notebooks made of them. ``origin`` says where the mistake comes from: issue 9's section 3
(which found that a self-check or the grader missed it) or a new one per task.
"""

import re
from dataclasses import dataclass
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parent.parent


def solution_cells(lesson):
    """The solution's code cells that define things (imports, functions), markers removed."""
    notebook = nbformat.read(str(ROOT / "solutions" / f"{lesson}.ipynb"), as_version=4)
    cells = []
    for cell in notebook.cells:
        if cell.cell_type != "code" or cell.metadata.get("q1course", {}).get("selfcheck"):
            continue
        if "### BEGIN SOLUTION" in cell.source or cell.source.lstrip().startswith(
            ("import", "from")
        ):
            cells.append(re.sub(r"(?m)^[ \t]*### (BEGIN|END) SOLUTION[ \t]*\n", "", cell.source))
    return cells


@dataclass(frozen=True)
class Mistake:
    name: str
    lesson: str
    function: str
    origin: str
    source: str
    check: str = ""  # "module.check" when not selfcheck.check_<function> (exercise 08's checks)
    task: str = ""  # the task id that loses points, when several tasks grade one function


E1, E2, E3, E4 = "01_hsv_segmentation", "02_centroid", "03_p_control_analysis", "04_closed_loop_sim"
E8 = "08_engineering"


def _solution_class(lesson, name, old, new):
    """The solution's cell from ``class name`` on, with ``old`` -> ``new`` in it.

    The rest of the cell comes too (exercise 08's given ``drive``), so that what uses the class is
    defined again next to the wrong one.
    """
    cell = next(c for c in solution_cells(lesson) if f"class {name}" in c)
    source = cell[cell.index(f"class {name}") :]
    assert old in source, old
    return source.replace(old, new)


_HSV = """def bgr_to_hsv(b, g, r):
    v = max(b, g, r)
    spread = v - min(b, g, r)
    s = 0 if v == 0 else {s}
    if spread == 0:
        hue_deg = 0.0
    elif v == r:
        hue_deg = 60 * (g - b) / spread
    elif v == g:
        hue_deg = 120 + 60 * (b - r) / spread
    else:
        hue_deg = 240 + 60 * (r - g) / spread
    hue_deg %= 360
    return {h}, s, v
"""

_CLEAN = """def clean(mask):
    kernel = np.ones(({k}, {k}), np.uint8)
    first = cv2.morphologyEx(mask, cv2.{first}, kernel)
    return {second}
"""

_BLOB = """def largest_blob_centroid(mask):
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    moments = cv2.moments({which})
    if moments["m00"] == 0:
        return None
    return moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]
"""

_DETECT = """def detect(bgr):
    mask = {mask}
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    largest = max(contours, key=cv2.contourArea)
    moments = cv2.moments(largest)
    if moments["m00"] == 0:
        return None
    return vision.Target(x=moments["m10"] / moments["m00"], y=moments["m01"] / moments["m00"],
                         area=float({area}))
"""

_COMMAND = """def article_command(target_x):
    error = IMAGE_CENTER_X - target_x
    angular_z = {angular}
    linear_x = 0.2 if {centred} else 0.05
    return Twist(linear_x=linear_x, angular_z=angular_z)
"""

_STOP = """class StopAtBall:
    def __init__(self):
        self.kp = 0.02
        self.stop_area = 6000.0
        self.last_side = 1.0

    def __call__(self, target):
        if target is None:
            return {lost}
        error = WIDTH / 2 - target.x
        if error != 0:
            self.last_side = math.copysign(1.0, error)
        angular_z = min(max(self.kp * error, -1.0), 1.0)
        if target.area >= self.stop_area:
            return {close}
        return Twist(linear_x=0.2 if abs(error) < 15 else 0.05, angular_z=angular_z)
"""

MISTAKES = [
    Mistake(
        "hsv_unrounded_floats",
        E1,
        "bgr_to_hsv",
        "issue 9, section 3",
        _HSV.format(s="255 * spread / v", h="(hue_deg / 2) % 180"),
    ),
    Mistake(
        "hsv_hue_180_not_wrapped",
        E1,
        "bgr_to_hsv",
        "issue 9, section 3 (task text)",
        _HSV.format(s="round(255 * spread / v)", h="round(hue_deg / 2)"),
    ),
    Mistake(
        "red_mask_rgb_conversion",
        E1,
        "red_mask",
        "new",
        """def red_mask(bgr):
    hsv = cv2.cvtColor(bgr, cv2.COLOR_RGB2HSV)
    low = cv2.inRange(hsv, np.array(LOWER1, np.uint8), np.array(UPPER1, np.uint8))
    high = cv2.inRange(hsv, np.array(LOWER2, np.uint8), np.array(UPPER2, np.uint8))
    return cv2.bitwise_or(low, high)
""",
    ),
    Mistake(
        "red_mask_second_range_from_170",
        E1,
        "red_mask",
        "review of exercise 01 (passed the self-check)",
        """def red_mask(bgr):
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    low = cv2.inRange(hsv, np.array(LOWER1, np.uint8), np.array(UPPER1, np.uint8))
    high = cv2.inRange(hsv, np.array((170, 100, 100), np.uint8), np.array(UPPER2, np.uint8))
    return cv2.bitwise_or(low, high)
""",
    ),
    Mistake(
        "clean_close_then_open",
        E1,
        "clean",
        "issue 9, section 3",
        _CLEAN.format(
            k=5, first="MORPH_CLOSE", second="cv2.morphologyEx(first, cv2.MORPH_OPEN, kernel)"
        ),
    ),
    Mistake(
        "clean_3x3_kernel",
        E1,
        "clean",
        "issue 9, section 3",
        _CLEAN.format(
            k=3, first="MORPH_OPEN", second="cv2.morphologyEx(first, cv2.MORPH_CLOSE, kernel)"
        ),
    ),
    Mistake(
        "clean_open_only",
        E1,
        "clean",
        "new",
        _CLEAN.format(k=5, first="MORPH_OPEN", second="first"),
    ),
    Mistake(
        "moments_x_y_swapped",
        E2,
        "moments_centroid",
        "new",
        """def moments_centroid(mask):
    rows, cols = np.nonzero(mask)
    if len(cols) == 0:
        return None
    return float(rows.mean()), float(cols.mean())
""",
    ),
    Mistake(
        "blob_first_contour",
        E2,
        "largest_blob_centroid",
        "issue 9, section 3",
        _BLOB.format(which="contours[0]"),
    ),
    Mistake(
        "blob_whole_mask_moments", E2, "largest_blob_centroid", "new", _BLOB.format(which="mask")
    ),
    Mistake(
        "blob_without_m00_guard",
        E2,
        "largest_blob_centroid",
        "review of exercise 02 (passed the self-check)",
        _BLOB.format(which="max(contours, key=cv2.contourArea)").replace(
            """    if moments["m00"] == 0:
        return None
""",
            "",
        ),
    ),
    Mistake(
        "detect_first_contour",
        E2,
        "detect",
        "review of exercise 02 (full marks from the grader)",
        _DETECT.format(
            mask="vision.clean_mask(vision.hsv_mask(bgr))", area="cv2.contourArea(largest)"
        ).replace("largest = max(contours, key=cv2.contourArea)", "largest = contours[0]"),
    ),
    Mistake(
        "detect_without_clean_mask",
        E2,
        "detect",
        "issue 9, section 3",
        _DETECT.format(mask="vision.hsv_mask(bgr)", area="cv2.contourArea(largest)"),
    ),
    Mistake(
        "detect_area_as_pixel_count",
        E2,
        "detect",
        "new",
        _DETECT.format(
            mask="vision.clean_mask(vision.hsv_mask(bgr))", area="np.count_nonzero(mask)"
        ),
    ),
    Mistake(
        "bearing_fovy_as_horizontal",
        E2,
        "pixel_to_bearing",
        "new",
        """def pixel_to_bearing(x, width, height, fovy_deg):
    fx = (width / 2) / math.tan(math.radians(fovy_deg) / 2)
    return math.atan2((width - 1) / 2 - x, fx)
""",
    ),
    Mistake(
        "command_unclamped",
        E3,
        "article_command",
        "issue 9, section 3",
        _COMMAND.format(angular="KP * error", centred="abs(error) < 30"),
    ),
    Mistake(
        "command_switch_at_30_inclusive",
        E3,
        "article_command",
        "new",
        _COMMAND.format(
            angular="min(max(KP * error, -MAX_ANGULAR), MAX_ANGULAR)", centred="abs(error) <= 30"
        ),
    ),
    Mistake(
        "margins_gain_in_db",
        E3,
        "heading_margins",
        "new",
        """def heading_margins(kp, fx, delay):
    loop = ct.tf([kp * fx], [1.0, 0.0]) * ct.tf(*ct.pade(delay, 3))
    gain_margin, phase_margin, _, _, crossover, _ = ct.stability_margins(loop)
    return float(phase_margin), float(crossover), float(20 * np.log10(gain_margin))
""",
    ),
    Mistake(
        "max_kp_without_fx",
        E3,
        "max_stable_kp",
        "issue 9, section 3",
        """def max_stable_kp(fx, delay):
    return math.pi / (2 * delay)
""",
    ),
    Mistake(
        "max_kp_loop_without_delay",
        E3,
        "max_stable_kp",
        "new",
        """def max_stable_kp(fx, delay):
    kp = 1.0 / fx
    gain_margin = ct.stability_margins(ct.tf([kp * fx], [1.0, 0.0]))[0]
    return float(gain_margin * kp)
""",
    ),
    Mistake(
        "choose_kp_constant",
        E3,
        "choose_kp",
        "issue 9, section 3",
        """def choose_kp(fx, delay):
    return 0.0001
""",
    ),
    Mistake(
        "choose_kp_for_45_degrees",
        E3,
        "choose_kp",
        "new",
        """def choose_kp(fx, delay):
    return math.radians(90.0 - 45.0) / delay / fx
""",
    ),
    Mistake(
        "choose_kp_ignores_its_margin",
        E3,
        "choose_kp",
        "review of exercise 03 (passed the self-check, full marks from the grader)",
        """def choose_kp(fx, delay, min_phase_margin_deg=60.0):
    return math.radians(90.0 - 60.0) / delay / fx
""",
    ),
    Mistake(
        "wheels_full_track",
        E4,
        "wheel_speeds",
        "new",
        """def wheel_speeds(linear_x, angular_z, wheel_radius, track_width):
    left = (linear_x - angular_z * track_width) / wheel_radius
    right = (linear_x + angular_z * track_width) / wheel_radius
    return left, right
""",
    ),
    Mistake(
        "twist_half_track",
        E4,
        "body_twist",
        "new",
        """def body_twist(left, right, wheel_radius, track_width):
    return wheel_radius * (left + right) / 2, wheel_radius * (right - left) / (track_width / 2)
""",
    ),
    Mistake(
        "stop_never_searches",
        E4,
        "StopAtBall",
        "issue 9, section 3",
        _STOP.format(
            lost="Twist(linear_x=0.0, angular_z=0.0)",
            close="Twist(linear_x=0.0, angular_z=angular_z)",
        ),
    ),
    Mistake(
        "stop_by_publishing_nothing",
        E4,
        "StopAtBall",
        "new",
        _STOP.format(lost="Twist(linear_x=0.0, angular_z=0.5 * self.last_side)", close="None"),
    ),
    Mistake(
        "watchdog_stale_at_the_timeout",
        E8,
        "drive",
        "review of exercise 08 (passed the self-check, full marks from the grader)",
        _solution_class(
            E8,
            "SafetyLayer",
            "t - self.last_command > self.timeout",
            "t - self.last_command >= self.timeout",
        ),
        check="selfcheck08.check_watchdog",
        task="08.watchdog",
    ),
]
"""Every mistake; names are unique."""

WORDS = {
    "hsv_unrounded_floats": "ints, like OpenCV's 8-bit HSV",
    "hsv_hue_180_not_wrapped": "is outside OpenCV's 0..179",
    "red_mask_rgb_conversion": "pixels differ from the reference mask",
    "clean_close_then_open": "pixels differ from the reference mask",
    "clean_3x3_kernel": "pixels differ from the reference mask",
    "clean_open_only": "pixels differ from the reference mask",
    "moments_x_y_swapped": "px in at least one coordinate",
    "blob_first_contour": "off by more than 1 px in at least one coordinate",
    "blob_whole_mask_moments": "off by more than 1 px in at least one coordinate",
    "detect_without_clean_mask": "centroid off by more than 1 px in at least one coordinate",
    "detect_area_as_pixel_count": "area differs from the blob's contour area by more than 1 %",
    "bearing_fovy_as_horizontal": "angle is off by more than 1e-6 rad",
    "command_unclamped": "angular_z is not the article's clamped kp * error",
    "command_switch_at_30_inclusive": "linear_x is not the article's speed for this error",
    "margins_gain_in_db": "gain margin off by more than 1 % (a factor, not dB)",
    "max_kp_without_fx": "off by more than 1 %",
    "max_kp_loop_without_delay": "finite gain in rad/s per pixel",
    "choose_kp_constant": "a faster gain still keeps 60 degrees",
    "choose_kp_for_45_degrees": "leaves less than 60 degrees of phase margin",
    "wheels_full_track": "differs from the kinematics by more than 1e-9",
    "twist_half_track": "differs from the kinematics by more than 1e-9",
    "stop_never_searches": "within 0.35 m was asked",
    "stop_by_publishing_nothing": "pushed the ball",
    "red_mask_second_range_from_170": "pixels differ from the reference mask",
    "blob_without_m00_guard": "ZeroDivisionError",
    "detect_first_contour": "centroid off by more than 1 px in at least one coordinate",
    "choose_kp_ignores_its_margin": "a faster gain still keeps 45 degrees",
    "watchdog_stale_at_the_timeout": "stale means *more than* the timeout",
}
"""What the self-check prints about each mistake: the words of the grader's reason for it."""
FIRST_CASE_FAILS_OTHERWISE = {
    "blob_whole_mask_moments",
    "detect_without_clean_mask",
    "watchdog_stale_at_the_timeout",  # the grader names no rule for a differing step
}
"""Mistakes whose first failed hidden case fails for another reason than ``WORDS`` says."""


def defines(source, function):
    return f"def {function}(" in source or f"class {function}" in source


def with_mistakes(lesson, mistakes):
    """The solution's cells of ``lesson`` with each mistake's definition replacing the right one."""
    cells = []
    for cell in solution_cells(lesson):
        replaced = [m for m in mistakes if defines(cell, m.function)]
        # a cell may hold constants before its function: keep them, then redefine the function
        cells.append(cell if not replaced else cell + "\n\n\n" + replaced[0].source)
    return cells


def write_notebook(path, lesson, sources):
    notebook = nbformat.v4.new_notebook(
        metadata={
            "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"},
            "q1course": {"exercise": lesson},
        }
    )
    notebook.cells = [nbformat.v4.new_code_cell(source) for source in sources]
    for index, cell in enumerate(notebook.cells):
        cell.id = f"mistake-{index:02d}"
    nbformat.write(notebook, str(path))
