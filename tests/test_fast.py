"""q1course.fast against the article's detector (vision.find_target): the same answers on every
asset, on recorded closed-loop episodes and on synthetic frames built to break each shortcut."""

import cv2
import numpy as np
import pytest

from q1course import ASSETS, fast, images, latency, sim, vision

NAMES = sorted(p.stem for p in (ASSETS / "images").glob("*.png") if not p.stem.endswith("_mask"))


@pytest.fixture(scope="module")
def table():
    return fast.color_table()


@pytest.fixture(scope="module")
def episodes():
    """Frames of short closed-loop episodes at 320x240: ball at rest, moving, and out of view."""
    found = {}
    for scenario, seed in (("static", 3), ("moving", 5), ("behind", 1)):
        with sim.World(seed=seed, scenario=scenario, width=320, height=240) as world:
            found[scenario] = latency.record_frames(world, duration=1.5)[0]
    return found


def _ball_frame(size, center, radius, extra=()):
    image = np.full((*size, 3), (90, 140, 60), np.uint8)
    cv2.circle(image, center, radius, (30, 30, 220), -1)
    for c, r in extra:
        cv2.circle(image, c, r, (40, 20, 200), -1)
    return image


def test_hue_gap_is_what_no_box_covers():
    assert fast.hue_gap() == (11, 159)
    boxes = (((0, 50, 60), (20, 255, 255)), ((100, 50, 60), (179, 255, 255)))
    assert fast.hue_gap(boxes) == (21, 99)
    # three boxes leaving two gaps, boxes with different S/V, a single box: no single gap
    three = (
        ((0, 1, 1), (10, 255, 255)),
        ((50, 1, 1), (60, 255, 255)),
        ((170, 1, 1), (179, 255, 255)),
    )
    assert fast.hue_gap(three) is None
    assert (
        fast.hue_gap((((0, 100, 100), (10, 255, 255)), ((160, 90, 100), (179, 255, 255)))) is None
    )
    assert fast.hue_gap((((0, 100, 100), (10, 255, 255)),)) is None


@pytest.mark.parametrize("seed", range(4))
def test_one_range_mask_is_the_or_of_the_boxes(seed):
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    low_s, low_v = (int(v) for v in rng.integers(0, 200, 2))
    a, b = sorted(int(v) for v in rng.choice(np.arange(1, 179), 2, replace=False))
    boxes = (((0, low_s, low_v), (a, 255, 255)), ((b, low_s, low_v), (179, 255, 255)))
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    h, s, v = hsv[..., 0], hsv[..., 1], hsv[..., 2]
    expected = ((h <= a) | (h >= b)) & (s >= low_s) & (v >= low_v)
    np.testing.assert_array_equal(fast.one_range_mask(image, boxes), expected * np.uint8(255))
    np.testing.assert_array_equal(fast.one_range_mask(image), vision.hsv_mask(image))


def test_color_table_gives_the_article_mask(table):
    rng = np.random.default_rng(7)
    image = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    np.testing.assert_array_equal(fast.lut_mask(image, table), vision.hsv_mask(image))
    # index b + 256 g + 65536 r: pure red, pure green, and the article's bounds at hue 0
    assert table[255 << 16] == 255 and table[255 << 8] == 0 and table[255] == 0
    colours = rng.integers(0, 256, (1, 500, 3), dtype=np.uint8)
    b, g, r = colours[0].astype(np.int64).T
    codes = b + 256 * g + 65536 * r
    np.testing.assert_array_equal(table[codes], vision.hsv_mask(colours)[0])


@pytest.mark.parametrize("name", NAMES)
def test_every_variant_agrees_on_every_asset(name, table):
    image = images.load(name)
    expected = vision.find_target(image)
    tracker = fast.Tracker()
    exact = [
        fast.find_target_one_range(image),
        fast.find_target_lut(image, table),
        tracker.find_target(image),
        tracker.find_target(image),
    ]  # 2nd call: window only
    small = fast.find_target_downscaled(image)
    if expected is None:
        assert all(t is None for t in exact) and small is None
        return
    for got in exact:
        assert got.x == pytest.approx(expected.x, abs=1e-9)
        assert got.y == pytest.approx(expected.y, abs=1e-9)
        assert got.area == expected.area
    assert tracker.full_searches == 1 and tracker.window_searches == 1
    assert abs(small.x - expected.x) <= 1 and abs(small.y - expected.y) <= 1


@pytest.mark.parametrize("scenario", ["static", "moving", "behind"])
def test_every_variant_agrees_on_recorded_episodes(scenario, episodes, table):
    frames = episodes[scenario]
    variants = {
        "one": fast.find_target_one_range,
        "lut": lambda i: fast.find_target_lut(i, table),
        "small": fast.find_target_downscaled,
    }
    tracker = fast.Tracker()
    variants["tracker"] = tracker.find_target
    for name, detect in variants.items():
        found = fast.agreement(detect, frames)
        assert found.agrees, (name, found)
        assert found.max_px <= (1.0 if name == "small" else 1e-9), name
    lost = sum(vision.find_target(f) is None for f in frames)
    if scenario == "behind":
        assert lost == len(frames) and tracker.full_searches == len(frames)
    else:
        assert lost == 0 and tracker.full_searches == 1
        assert tracker.window_searches == len(frames) - 1


def test_tracker_searches_the_full_frame_when_the_ball_crosses_the_window():
    tracker = fast.Tracker(margin=4)
    frames = [_ball_frame((240, 320), (100 + 30 * k, 120), 12) for k in range(5)]
    found = fast.agreement(tracker.find_target, frames)
    assert found.agrees and found.max_px < 1e-9
    assert tracker.full_searches == 5  # each 30 px jump leaves the 2 r + 4 px window


def test_tracker_keeps_its_ball_when_a_bigger_one_appears_outside_the_window():
    """The one designed difference: the article's detector jumps to the bigger blob."""
    tracker = fast.Tracker()
    first = _ball_frame((240, 320), (60, 60), 10)
    second = _ball_frame((240, 320), (60, 60), 10, extra=[((250, 180), 30)])
    assert tracker.find_target(first) == vision.find_target(first)
    kept = tracker.find_target(second)
    assert (round(kept.x), round(kept.y)) == (60, 60)
    jumped = vision.find_target(second)
    assert (round(jumped.x), round(jumped.y)) == (250, 180)
    assert tracker.full_searches == 1
    tracker.reset()
    assert tracker.find_target(second) == jumped and tracker.full_searches == 1


def test_downscaled_maps_back_to_full_image_pixels():
    image = _ball_frame((480, 640), (401, 253), 40)
    for factor in (2, 3, 4):
        got, expected = fast.find_target_downscaled(image, factor), vision.find_target(image)
        assert abs(got.x - expected.x) <= 1 and abs(got.y - expected.y) <= 1
        assert got.area == pytest.approx(expected.area, rel=0.1)
    assert fast.find_target_downscaled(image, 1) == vision.find_target(image)


def test_bad_arguments_name_themselves(table):
    image = images.load("test_ball")
    with pytest.raises(ValueError, match="factor"):
        fast.find_target_downscaled(image, 0)
    with pytest.raises(TypeError, match="table"):
        fast.lut_mask(image, table[:10])
    with pytest.raises(ValueError, match="grow"):
        fast.Tracker(grow=0.5)
    with pytest.raises(ValueError, match="bgr must have shape"):
        fast.Tracker().find_target(image[..., 0])
    with pytest.raises(TypeError, match="candidate"):
        fast.agreement(None, [image])
