"""The HSV explorer: its sliders drive the article's mask, and it shows a still picture headless."""

import base64

import cv2
import numpy as np
import pytest

from q1course import data, images, randomize, vision, viz, widgets


def _frame(name):
    return data.Frame(images.load(name), images.load_mask(name), {}, randomize.Conditions(), "", 0)


@pytest.fixture(scope="module")
def frames():
    return {"bright": _frame("bright"), "dim": _frame("dim")}


def _article_mask(bgr, hue_bands, saturation, value):
    # The article's mask written out: two inRange calls OR-ed, then open and close with 5x5 ones.
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    bands = [
        cv2.inRange(
            hsv,
            np.array([low, saturation[0], value[0]], np.uint8),
            np.array([high, saturation[1], value[1]], np.uint8),
        )
        for low, high in hue_bands
    ]
    kernel = np.ones((5, 5), np.uint8)
    opened = cv2.morphologyEx(bands[0] | bands[1], cv2.MORPH_OPEN, kernel)
    return cv2.morphologyEx(opened, cv2.MORPH_CLOSE, kernel)


def _shown(explorer):
    return cv2.imdecode(np.frombuffer(explorer.image.value, np.uint8), cv2.IMREAD_COLOR)


def test_it_starts_at_the_article_thresholds_and_shows_their_mask(frames):
    explorer = widgets.hsv_explorer(frames)
    assert explorer.ranges == vision.RED
    frame = frames["bright"]
    expected = _article_mask(frame.bgr, [(0, 10), (160, 179)], (100, 255), (100, 255))
    np.testing.assert_array_equal(explorer.mask, expected)
    picture = _shown(explorer)
    width = frame.bgr.shape[1]
    assert picture.shape == (480, 2 * width, 3)
    np.testing.assert_array_equal(
        picture[:, width:], viz.mask_overlay(frame.bgr, expected, frame.ball)
    )


def test_moving_a_slider_redraws_the_mask_of_the_new_thresholds(frames):
    explorer = widgets.hsv_explorer(frames, crop=(slice(200, 300), slice(260, 380)))
    explorer.scene.value = "dim"
    frame, before = frames["dim"], explorer.image.value
    assert "no target" in explorer.readout.value  # V >= 100 misses the dim ball
    explorer.value.set_state({"value": [20, 255]})  # what a browser's slider sends
    expected = _article_mask(frame.bgr, [(0, 10), (160, 179)], (100, 255), (20, 255))
    np.testing.assert_array_equal(explorer.mask, expected)
    assert explorer.image.value != before
    assert "IoU with the ball 1.00" in explorer.readout.value
    overlay = viz.mask_overlay(frame.bgr, expected, frame.ball)
    np.testing.assert_array_equal(_shown(explorer)[:, 120:], overlay[200:300, 260:380])

    explorer.hue_bands[0].value = (1, 10)  # most of this ball has hue 0
    narrower = _article_mask(frame.bgr, [(1, 10), (160, 179)], (100, 255), (20, 255))
    assert 0 < np.count_nonzero(narrower) < np.count_nonzero(expected) / 2
    np.testing.assert_array_equal(explorer.mask, narrower)
    overlay = viz.mask_overlay(frame.bgr, narrower, frame.ball)
    np.testing.assert_array_equal(_shown(explorer)[:, 120:], overlay[200:300, 260:380])
    assert explorer.ranges == (((1, 100, 20), (10, 255, 255)), ((160, 100, 20), (179, 255, 255)))


def test_the_scene_menu_switches_the_frame(frames):
    explorer = widgets.hsv_explorer(frames)
    explorer.scene.value = "dim"
    # Left: the dim frame itself, below the "no target" its detector writes at the top.
    np.testing.assert_array_equal(_shown(explorer)[60:, :640], frames["dim"].bgr[60:])
    assert explorer.readout.value.startswith("dim: mask 0 px")


def test_headless_output_is_a_png_and_a_short_fixed_text(frames):
    bundle = widgets.hsv_explorer(frames)._repr_mimebundle_()
    assert bundle["text/plain"] == (
        "HSV explorer, 2 scenes: hue 0-10 or 160-179, S 100-255, V 100-255 "
        "(run the notebook to move the sliders)"
    )
    picture = cv2.imdecode(
        np.frombuffer(base64.b64decode(bundle["image/png"]), np.uint8), cv2.IMREAD_COLOR
    )
    assert picture.shape == (480, 1280, 3)
    assert "model_id" in bundle["application/vnd.jupyter.widget-view+json"]


def test_a_bare_image_gets_no_scene_menu_and_the_mask_in_green():
    bgr = images.load("bright")
    explorer = widgets.hsv_explorer(bgr)
    assert explorer.scene not in explorer.box.children
    right = _shown(explorer)[:, 640:]
    mask = explorer.mask != 0
    assert mask.any() and (right[mask] == (0, 200, 0)).all()


def test_bad_input_is_named():
    bgr = images.load("bright")
    with pytest.raises(TypeError, match=r"frames\['a'\] must be a numpy array"):
        widgets.hsv_explorer({"a": [[1, 2, 3]]})
    with pytest.raises(ValueError, match=r"frames\['frame'\] must have shape \(H, W, 3\)"):
        widgets.hsv_explorer(bgr[:, :, 0])
    with pytest.raises(TypeError, match="frames must be a dict of name -> frame, or one frame"):
        widgets.hsv_explorer([bgr, bgr])
    with pytest.raises(ValueError, match="at least one frame"):
        widgets.hsv_explorer({})
    with pytest.raises(ValueError, match="two hue bands with the same saturation and value"):
        widgets.hsv_explorer(bgr, ranges=vision.RED[:1])
    with pytest.raises(ValueError, match="two hue bands with the same saturation and value"):
        widgets.hsv_explorer(bgr, ranges=(vision.RED[0], ((160, 50, 100), (179, 255, 255))))
    with pytest.raises(ValueError, match=r"upper hue .* must be an int >= 0 and <= 179, got 200"):
        widgets.hsv_explorer(bgr, ranges=(vision.RED[0], ((160, 100, 100), (200, 255, 255))))
    with pytest.raises(TypeError, match="crop must be a \\(rows, cols\\) tuple"):
        widgets.hsv_explorer(bgr, crop=slice(0, 10))
    with pytest.raises(ValueError, match="crop .* leaves nothing"):
        widgets.hsv_explorer(bgr, crop=(slice(500, 600), slice(None)))
