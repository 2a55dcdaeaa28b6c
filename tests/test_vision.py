"""q1course.vision against independent truths: the article's algorithm written plainly, the
ground truth rendered with the assets, and synthetic images whose answer is known by
construction."""

import json
import math

import cv2
import numpy as np
import pytest

from q1course import ASSETS, camera, vision

IMAGES = ASSETS / "images"
GROUND_TRUTH = json.loads((IMAGES / "ground_truth.json").read_text())
NAMES = sorted(GROUND_TRUTH)
BALL_RADIUS_M = 0.04  # the article's ball in the simulated arena (q1course.sim.BALL_RADIUS)
BACKGROUND_BGR = (90, 140, 60)  # a dull green: hue ~50, nowhere near red


# --- the article's color_detector, written plainly (the reference find_target must match) ------
def article_detector(bgr):
    """(cx, cy) as the article publishes them (int pixels), or None when it publishes nothing."""
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    lower1, upper1 = np.array([0, 100, 100]), np.array([10, 255, 255])
    lower2, upper2 = np.array([160, 100, 100]), np.array([179, 255, 255])
    mask = cv2.inRange(hsv, lower1, upper1) | cv2.inRange(hsv, lower2, upper2)
    kernel = np.ones((5, 5), np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    largest = max(contours, key=cv2.contourArea)
    m = cv2.moments(largest)
    if m["m00"] == 0:
        return None
    return int(m["m10"] / m["m00"]), int(m["m01"] / m["m00"])


def load(name):
    image = cv2.imread(str(IMAGES / f"{name}.png"), cv2.IMREAD_COLOR)
    assert image is not None, f"missing asset {name}.png"
    return image


def load_mask(name):
    mask = cv2.imread(str(IMAGES / f"{name}_mask.png"), cv2.IMREAD_GRAYSCALE)
    assert mask is not None, f"missing asset {name}_mask.png"
    return mask > 0


def bgr_of_hsv(h, s=255, v=255):
    """The BGR colour OpenCV converts from an 8-bit HSV triple."""
    return tuple(int(c) for c in cv2.cvtColor(np.uint8([[[h, s, v]]]), cv2.COLOR_HSV2BGR)[0, 0])


def scene(circles, size=(480, 640), background=BACKGROUND_BGR):
    """A synthetic image: filled circles ((x, y), radius, bgr) drawn on a plain background."""
    image = np.full((*size, 3), background, np.uint8)
    for center, radius, colour in circles:
        cv2.circle(image, center, radius, colour, -1)
    return image


def assert_agrees_with_article(image):
    target, expected = vision.find_target(image), article_detector(image)
    if expected is None:
        assert target is None
        return
    assert target is not None
    # The article truncates to int; find_target keeps the float, so they agree within 1 px.
    assert abs(target.x - expected[0]) < 1 and abs(target.y - expected[1]) < 1
    assert (int(target.x), int(target.y)) == expected


# --- the article's algorithm ---------------------------------------------------------------------
def test_red_is_the_articles_two_ranges():
    assert [(tuple(r.lower), tuple(r.upper)) for r in vision.RED] == [
        ((0, 100, 100), (10, 255, 255)),
        ((160, 100, 100), (179, 255, 255)),
    ]


@pytest.mark.parametrize("name", NAMES)
def test_find_target_agrees_with_article_on_every_asset(name):
    assert_agrees_with_article(load(name))


def test_find_target_agrees_with_article_on_synthetic_scenes():
    rng = np.random.default_rng(7)
    for _ in range(40):
        circles = [
            (
                (int(rng.integers(0, 640)), int(rng.integers(0, 480))),
                int(rng.integers(1, 60)),
                bgr_of_hsv(
                    int(rng.choice([0, 5, 10, 12, 150, 158, 165, 175, 179])),
                    int(rng.integers(60, 256)),
                    int(rng.integers(60, 256)),
                ),
            )
            for _ in range(int(rng.integers(0, 5)))
        ]
        image = scene(circles)
        noise = rng.integers(-40, 41, image.shape)
        assert_agrees_with_article(np.clip(image + noise, 0, 255).astype(np.uint8))


def test_hsv_mask_is_inrange_of_the_two_red_ranges_on_random_colours():
    image = np.random.default_rng(0).integers(0, 256, (300, 400, 3), dtype=np.uint8)
    h, s, v = cv2.split(cv2.cvtColor(image, cv2.COLOR_BGR2HSV))
    expected = ((h <= 10) | (h >= 160)) & (s >= 100) & (v >= 100)
    mask = vision.hsv_mask(image)
    assert mask.dtype == np.uint8 and mask.shape == (300, 400)
    assert set(np.unique(mask)) <= {0, 255}
    np.testing.assert_array_equal(mask > 0, expected)


@pytest.mark.parametrize(
    "ranges",
    [
        [((20, 50, 50), (40, 255, 255))],  # one box (yellow)
        [((0, 100, 100), (10, 255, 255)), ((160, 80, 100), (179, 255, 255))],  # S bounds differ
        [
            ((0, 100, 100), (10, 255, 255)),
            ((30, 100, 100), (40, 255, 255)),
            ((160, 100, 100), (179, 255, 255)),
        ],  # hues left out: two gaps
        [((0, 0, 0), (90, 255, 255)), ((80, 0, 0), (179, 255, 255))],  # every hue covered
        [((100, 120, 60), (130, 255, 200)), ((125, 120, 60), (140, 255, 200))],  # overlapping boxes
    ],
)
def test_hsv_mask_is_the_union_of_inrange_for_any_ranges(ranges):
    image = np.random.default_rng(1).integers(0, 256, (200, 300, 3), dtype=np.uint8)
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    expected = np.zeros((200, 300), bool)
    for lower, upper in ranges:
        expected |= cv2.inRange(hsv, np.array(lower), np.array(upper)) > 0
    np.testing.assert_array_equal(vision.hsv_mask(image, ranges) > 0, expected)


# --- hue wrap-around ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "hue, is_red",
    [
        (0, True),
        (5, True),
        (10, True),
        (175, True),
        (179, True),
        (160, True),
        (15, False),
        (30, False),
        (60, False),
        (120, False),
        (150, False),
    ],
)
def test_red_wraps_around_hue_zero(hue, is_red):
    image = scene([((320, 240), 50, bgr_of_hsv(hue))])
    target = vision.find_target(image)
    if is_red:
        assert target is not None
        assert target.x == pytest.approx(320, abs=0.01) and target.y == pytest.approx(240, abs=0.01)
    else:
        assert target is None


def test_hue_175_and_5_are_both_red_but_each_range_sees_only_one():
    low, high = vision.RED
    image = scene([((160, 240), 40, bgr_of_hsv(5)), ((480, 240), 40, bgr_of_hsv(175))])
    both = vision.hsv_mask(image) > 0
    assert both[240, 160] and both[240, 480]
    only_low = vision.hsv_mask(image, [low]) > 0
    only_high = vision.hsv_mask(image, [high]) > 0
    assert only_low[240, 160] and not only_low[240, 480]
    assert only_high[240, 480] and not only_high[240, 160]


@pytest.mark.parametrize(
    "s, v, is_red",
    [(255, 255, True), (100, 255, True), (255, 100, True), (90, 255, False), (255, 90, False)],
)
def test_pale_and_dark_reds_are_not_red(s, v, is_red):
    image = scene([((320, 240), 50, bgr_of_hsv(0, s, v))])
    assert (vision.find_target(image) is not None) == is_red


# --- morphology, contours, centroid --------------------------------------------------------------
def test_open_removes_specks_narrower_than_the_kernel_and_close_fills_holes():
    mask = np.zeros((100, 100), np.uint8)
    mask[10:14, 10:14] = 255  # a 4x4 speck: narrower than 5, opened away
    mask[30:70, 30:70] = 255  # a 40x40 square, kept exactly...
    mask[48:51, 48:51] = 0  # ...with a 3x3 hole, closed
    cleaned = vision.clean_mask(mask)
    expected = np.zeros_like(mask)
    expected[30:70, 30:70] = 255
    np.testing.assert_array_equal(cleaned, expected)
    # A smaller kernel keeps the speck; a 5x5 square survives a 5x5 opening.
    assert vision.clean_mask(mask, kernel_size=3)[10:14, 10:14].all()
    mask[80:85, 80:85] = 255
    assert vision.clean_mask(mask)[80:85, 80:85].all()


def test_clean_mask_accepts_bool_masks():
    mask = np.zeros((50, 50), bool)
    mask[10:30, 10:30] = True
    np.testing.assert_array_equal(vision.clean_mask(mask), mask.astype(np.uint8) * 255)


def test_clean_mask_returns_0_255_for_a_0_1_mask():
    # Regression: a 0/1 mask came back 0/1 although the docstring promises 0/255.
    mask = np.zeros((40, 40), np.uint8)
    mask[5:25, 8:30] = 1
    mask[33, 33] = 1  # a speck, opened away
    cleaned = vision.clean_mask(mask)
    expected = np.zeros_like(mask)
    expected[5:25, 8:30] = 255
    np.testing.assert_array_equal(cleaned, expected)
    np.testing.assert_array_equal(vision.clean_mask(mask * 7), expected)  # any non-zero is set


def test_clean_mask_is_open_then_close_in_that_order():
    # Two 12x12 squares 3 px apart and a 1-px line 4 px below them. Open (first) deletes the line,
    # then close bridges the gap: exactly the rectangle rows 10..21, columns 10..36. Closing first
    # would glue the line to the squares (4 px < 5), and opening would then keep the bridge.
    mask = np.zeros((40, 60), np.uint8)
    mask[10:22, 10:22] = 255
    mask[10:22, 25:37] = 255
    mask[26, 5:55] = 255
    expected = np.zeros_like(mask)
    expected[10:22, 10:37] = 255
    np.testing.assert_array_equal(vision.clean_mask(mask), expected)


def test_largest_blob_and_centroid_of_a_drawn_disc():
    mask = np.zeros((200, 300), np.uint8)
    cv2.circle(mask, (200, 120), 40, 255, -1)
    cv2.circle(mask, (60, 60), 25, 255, -1)
    contour = vision.largest_blob(mask)
    assert contour is not None
    x, y = vision.centroid(contour)
    assert (x, y) == pytest.approx((200, 120), abs=1e-6)  # a disc is symmetric about its centre
    # The contour runs through the boundary pixels' centres, so it encloses a little less than
    # the disc's pi r^2 pixels: between pi (r - 1)^2 and pi r^2.
    area = cv2.contourArea(contour)
    assert math.pi * 39**2 < area < math.pi * 40**2
    assert vision.largest_blob(mask, min_area=math.pi * 40**2) is None
    assert vision.largest_blob(np.zeros((10, 10), np.uint8)) is None


def test_centroid_of_a_rectangle_is_its_middle():
    contour = np.array([[[10, 20]], [[10, 60]], [[50, 60]], [[50, 20]]], np.int32)
    assert vision.centroid(contour) == pytest.approx((30, 40))
    assert vision.centroid(np.array([[[5, 5]], [[9, 5]]], np.int32)) is None  # a line: m00 == 0


def test_find_target_takes_the_largest_red_blob_and_reports_its_area():
    image = scene(
        [
            ((150, 300), 20, (0, 0, 255)),
            ((450, 200), 45, (0, 0, 230)),
            ((320, 100), 60, (0, 140, 255)),
        ]
    )  # the largest blob is orange: not red
    target = vision.find_target(image)
    assert (target.x, target.y) == pytest.approx((450, 200), abs=0.01)
    assert math.pi * 44**2 < target.area < math.pi * 45**2
    assert isinstance(target.x, float) and isinstance(target.area, float)


def test_min_area_rejects_small_blobs():
    image = scene([((300, 200), 10, (0, 0, 255))])
    assert vision.find_target(image) is not None
    assert vision.find_target(image, min_area=400) is None  # pi 10^2 ~ 314 px < 400
    area = vision.find_target(image).area
    assert vision.find_target(image, min_area=area) is not None  # "below min_area" is strict


def test_specks_smaller_than_the_kernel_are_no_target():
    image = scene([])
    image[100:104, 100:104] = (0, 0, 255)  # 4x4 red: opened away by the 5x5 kernel
    assert vision.find_target(image) is None
    assert vision.find_target(image, kernel_size=3) is not None


@pytest.mark.parametrize(
    "image",
    [scene([]), np.zeros((480, 640, 3), np.uint8), np.full((480, 640, 3), 255, np.uint8)],
    ids=["green", "black", "white"],
)
def test_no_red_no_target(image):
    assert vision.find_target(image) is None


def test_no_ball_asset_has_no_target():
    assert vision.find_target(load("no_ball")) is None


# --- ground truth of the rendered assets ----------------------------------------------------------
def _centroid_tolerance(distance_m):
    """How far (pixels) the detector's centroid may sit from the ball's visible-pixel centroid.

    The colour threshold sees the lit part of the ball: its shaded underside falls below V = 100
    and is lost (recall about 0.5 to 0.8 on these assets, see notebook 01). Losing the lower half
    of a disc of radius r moves the centroid of what is left by 4 r / (3 pi) ~ 0.42 r, so allow
    0.5 r, with r the ball's projected radius fx * 0.04 m / distance (from the geometry, not from
    the detector); plus 1 px because the contour runs through boundary pixel centres.
    """
    radius_px = camera.Q1_CAMERA.fx * BALL_RADIUS_M / distance_m
    return 1.0 + 0.5 * radius_px


def test_ground_truth_matches_its_masks():
    for name, truth in GROUND_TRUTH.items():
        mask = load_mask(name)
        assert int(mask.sum()) == truth["area_px"], name
        if truth["area_px"]:
            rows, cols = np.nonzero(mask)
            assert cols.mean() == pytest.approx(truth["centroid_x"])
            assert rows.mean() == pytest.approx(truth["centroid_y"])


LIT = [n for n in NAMES if GROUND_TRUTH[n]["area_px"] > 0 and GROUND_TRUTH[n]["lighting"] >= 1.0]
DIM = [n for n in NAMES if GROUND_TRUTH[n]["area_px"] > 0 and GROUND_TRUTH[n]["lighting"] < 1.0]


@pytest.mark.parametrize("name", LIT)
def test_find_target_near_the_ground_truth_centroid(name):
    truth = GROUND_TRUTH[name]
    target = vision.find_target(load(name))
    assert target is not None
    error = math.hypot(target.x - truth["centroid_x"], target.y - truth["centroid_y"])
    assert error <= _centroid_tolerance(truth["distance_m"]), f"{name}: {error:.1f} px off"
    assert target.area <= truth["area_px"]  # the detector never sees more ball than there is


@pytest.mark.parametrize("name", DIM)
def test_dim_light_puts_the_ball_below_the_articles_value_threshold(name):
    # What lesson 1 teaches: in dim light every ball pixel has V < 100, so the article's RED
    # finds nothing; a lower V bound finds the ball where the ground truth has it.
    value = cv2.cvtColor(load(name), cv2.COLOR_BGR2HSV)[:, :, 2][load_mask(name)]
    assert value.max() < 100
    assert vision.find_target(load(name)) is None
    dark_red = [((0, 100, 20), (10, 255, 255)), ((160, 100, 20), (179, 255, 255))]
    target = vision.find_target(load(name), ranges=dark_red)
    truth = GROUND_TRUTH[name]
    assert math.hypot(
        target.x - truth["centroid_x"], target.y - truth["centroid_y"]
    ) <= _centroid_tolerance(truth["distance_m"])


@pytest.mark.parametrize("name", LIT)
def test_red_mask_is_precise_on_the_assets(name):
    # In normal light, what the cleaned red mask marks is (almost all) ball: distractors of other
    # hues stay out. The smaller red block of "second_red" is red, so it counts against. (In dim
    # light the mask is empty: see the test above.)
    mask = vision.clean_mask(vision.hsv_mask(load(name))) > 0
    truth = load_mask(name)
    assert mask.any()
    precision = (mask & truth).sum() / mask.sum()
    floor = 0.85 if name == "second_red" else 0.97
    assert precision >= floor


@pytest.mark.parametrize("name", DIM)
def test_red_mask_is_empty_in_dim_light(name):
    assert not vision.clean_mask(vision.hsv_mask(load(name))).any()


# --- views and layouts ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ball_image():
    return scene([((400, 260), 50, bgr_of_hsv(3, 230, 220))])


def test_crop_finds_the_same_ball_shifted(ball_image):
    full = vision.find_target(ball_image)
    crop = ball_image[100:420, 250:600]
    assert not crop.flags.c_contiguous
    target = vision.find_target(crop)
    assert (target.x + 250, target.y + 100) == pytest.approx((full.x, full.y), abs=1e-6)


def test_strided_view_finds_the_ball_at_half_scale(ball_image):
    full = vision.find_target(ball_image)
    half = vision.find_target(ball_image[::2, ::2])
    assert (half.x * 2, half.y * 2) == pytest.approx((full.x, full.y), abs=1.0)


def test_channel_reversed_views_work(ball_image):
    rgb = ball_image[:, :, ::-1]  # an RGB view: the ball is now blue to a BGR detector
    assert vision.find_target(rgb) is None
    back = rgb[:, :, ::-1]  # BGR again, through two negative-stride views
    assert vision.find_target(back) == vision.find_target(ball_image)
    assert vision.find_target(np.asfortranarray(ball_image)) == vision.find_target(ball_image)


def test_read_only_images_work_and_inputs_are_not_modified(ball_image):
    frozen = ball_image.copy()
    frozen.flags.writeable = False
    assert vision.find_target(frozen) == vision.find_target(ball_image)
    annotated = vision.draw_target(frozen, vision.find_target(frozen))
    np.testing.assert_array_equal(frozen, ball_image)
    assert annotated.flags.writeable


# --- draw_target --------------------------------------------------------------------------------
def test_draw_target_marks_the_centroid_green_on_a_copy(ball_image):
    target = vision.find_target(ball_image)
    annotated = vision.draw_target(ball_image, target)
    assert annotated.shape == ball_image.shape and annotated is not ball_image
    assert tuple(annotated[int(target.y), int(target.x)]) == (0, 255, 0)
    assert (annotated != ball_image).any(axis=2).sum() > 200  # dot and label were drawn
    assert not (ball_image == (0, 255, 0)).all(axis=2).any()  # the original is untouched


def test_draw_target_without_target_writes_no_target(ball_image):
    annotated = vision.draw_target(ball_image, None)
    changed = (annotated != ball_image).any(axis=2)
    assert changed.any() and not changed[200:, :].any()  # a label at the top, nothing else


def test_draw_target_rejects_what_is_not_a_target(ball_image):
    with pytest.raises(TypeError, match="target"):
        vision.draw_target(ball_image, (10, 20))


# --- bad input: clear errors naming the argument, never an OpenCV assertion ----------------------
BAD_IMAGES = [
    ("a list", [[[0, 0, 255]]], TypeError),
    ("empty", np.zeros((0, 0, 3), np.uint8), ValueError),
    ("zero width", np.zeros((10, 0, 3), np.uint8), ValueError),
    ("float image", np.zeros((10, 10, 3), np.float32), TypeError),
    ("uint16 image", np.zeros((10, 10, 3), np.uint16), TypeError),
    ("2-D grayscale", np.zeros((10, 10), np.uint8), ValueError),
    ("4 channels", np.zeros((10, 10, 4), np.uint8), ValueError),
    ("1-D", np.zeros(30, np.uint8), ValueError),
    ("None", None, TypeError),
]


@pytest.mark.parametrize("what, image, error", BAD_IMAGES, ids=[b[0] for b in BAD_IMAGES])
@pytest.mark.parametrize(
    "function",
    [vision.find_target, vision.hsv_mask, lambda bgr: vision.draw_target(bgr, None)],
    ids=["find_target", "hsv_mask", "draw_target"],
)
def test_bad_images_raise_clear_errors(function, what, image, error):
    with pytest.raises(error, match="bgr") as info:
        function(image)
    assert not isinstance(info.value, cv2.error)
    if what == "2-D grayscale":
        assert "grayscale" in str(info.value)


@pytest.mark.parametrize(
    "kernel_size, error",
    [
        (0, ValueError),
        (-3, ValueError),
        (4, ValueError),
        (2, ValueError),
        (2.5, TypeError),
        (5.0, TypeError),
        ("5", TypeError),
        (True, TypeError),
        (None, TypeError),
    ],
)
def test_bad_kernel_sizes_raise_clear_errors(kernel_size, error, ball_image):
    for call in (
        lambda: vision.find_target(ball_image, kernel_size=kernel_size),
        lambda: vision.clean_mask(np.zeros((10, 10), np.uint8), kernel_size=kernel_size),
    ):
        with pytest.raises(error, match="kernel_size") as info:
            call()
        assert not isinstance(info.value, cv2.error)


@pytest.mark.parametrize(
    "mask, error",
    [
        ([[0, 255]], TypeError),
        (np.zeros((0, 5), np.uint8), ValueError),
        (np.zeros((5, 5), np.float64), TypeError),
        (np.zeros((5, 5, 3), np.uint8), ValueError),
    ],
)
def test_bad_masks_raise_clear_errors(mask, error):
    for function in (vision.clean_mask, vision.largest_blob):
        with pytest.raises(error, match="mask"):
            function(mask)


@pytest.mark.parametrize(
    "min_area, error",
    [
        (-1, ValueError),
        (float("nan"), ValueError),
        (float("inf"), ValueError),
        ("big", TypeError),
        (None, TypeError),
    ],
)
def test_bad_min_area_raises_clear_errors(min_area, error, ball_image):
    with pytest.raises(error, match="min_area"):
        vision.find_target(ball_image, min_area=min_area)


@pytest.mark.parametrize(
    "ranges, error",
    [
        ([], ValueError),
        ((0, 100, 100), TypeError),  # one triple, not (lower, upper) pairs
        ([((0, 100), (10, 255))], ValueError),  # two values per bound
        ([((0, 100, 100), (10, 255, 300))], ValueError),  # beyond 8 bits
        ([((0, 100, 100), (10, 255, "x"))], TypeError),
        (None, TypeError),
        ([((0, 100, 100), (200, 255, 255))], ValueError),  # hue in degrees: OpenCV's is 0..179
        ([((0, 100, 100), (10, 256, 255))], ValueError),
        ([((-1, 100, 100), (10, 255, 255))], ValueError),
        ([((10, 100, 100), (0, 255, 255))], ValueError),  # lower above upper: matches nothing
        ([((0, 100, 100), (10.5, 255, 255))], TypeError),  # a float was truncated silently
    ],
)
def test_bad_ranges_raise_clear_errors(ranges, error, ball_image):
    with pytest.raises(error, match="ranges") as info:
        vision.find_target(ball_image, ranges=ranges)
    assert not isinstance(info.value, cv2.error)
