"""q1course.metrics (mask scores against hand counts) and q1course.viz (figures and tables draw)."""

import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from q1course import images, metrics, viz  # noqa: E402


def test_mask_scores_count_pixels():
    truth = np.zeros((10, 10), np.uint8)
    truth[0:4, 0:5] = 255  # 20 true pixels
    predicted = np.zeros((10, 10), bool)
    predicted[2:6, 0:5] = True  # 20 marked, 10 of them true
    scores = metrics.mask_scores(predicted, truth)
    assert (scores.true_positives, scores.false_positives, scores.false_negatives) == (10, 10, 10)
    assert scores.precision == 0.5 and scores.recall == 0.5 and scores.iou == pytest.approx(1 / 3)


def _ratios(scores):
    return scores.precision, scores.recall, scores.iou


def test_mask_scores_of_perfect_and_empty_masks():
    mask = np.zeros((5, 5), np.uint8)
    mask[1:3, 1:3] = 1
    assert _ratios(metrics.mask_scores(mask, mask * 255)) == (1.0, 1.0, 1.0)
    empty = np.zeros((5, 5), np.uint8)
    nothing_marked = metrics.mask_scores(empty, mask)
    assert (
        math.isnan(nothing_marked.precision)
        and nothing_marked.recall == 0.0
        and nothing_marked.iou == 0.0
    )
    assert all(math.isnan(v) for v in _ratios(metrics.mask_scores(empty, empty)))


def test_mask_scores_reject_bad_masks():
    with pytest.raises(ValueError, match="same shape"):
        metrics.mask_scores(np.zeros((4, 4), bool), np.zeros((4, 5), bool))
    with pytest.raises(TypeError, match="predicted"):
        metrics.mask_scores([[0, 1]], np.zeros((1, 2), bool))
    with pytest.raises(TypeError, match="predicted"):
        metrics.mask_scores(np.zeros((4, 4)), np.zeros((4, 4), bool))  # float64: not a mask
    with pytest.raises(ValueError, match="truth"):
        metrics.mask_scores(np.zeros((4, 4), bool), np.zeros((4, 4, 3), np.uint8))


# --- the tables, on hand-built test images whose counts are known by construction --------------
RED_BGR, GREY_BGR = (0, 0, 255), (128, 128, 128)


@pytest.fixture
def hand_built_images(monkeypatch):
    """Two 100x160 scenes in place of the course's test images.

    "square": a red 20x20 square at rows 40..59, columns 50..69, plus a red 2x2 speck (removed by
    the 5x5 opening), while the true ball is the 20x20 square 5 columns to the right. So the
    colour threshold marks 404 pixels, the cleaned mask 400; 300 are ball (TP), 100 not (FP) and
    100 ball pixels are missed (FN): precision = recall = 0.75, IoU = 300/500 = 0.6. The detected
    centroid is (59.5, 49.5), the true one (64.5, 49.5): 5 px apart.
    "empty": grey, no ball.
    """
    image = np.full((100, 160, 3), GREY_BGR, np.uint8)
    image[40:60, 50:70] = RED_BGR
    image[5:7, 5:7] = RED_BGR
    truth = np.zeros((100, 160), np.uint8)
    truth[40:60, 55:75] = 255
    scenes = {
        "square": (image, truth, images.GroundTruth("", True, 400, 64.5, 49.5, 0.1, 2.0, 1.0)),
        "empty": (
            np.full((100, 160, 3), GREY_BGR, np.uint8),
            np.zeros((100, 160), np.uint8),
            images.GroundTruth("", False, 0, None, None, -0.2, 3.0, 0.5),
        ),
    }
    monkeypatch.setattr(images, "names", lambda: list(scenes))
    monkeypatch.setattr(images, "load", lambda name: scenes[name][0].copy())
    monkeypatch.setattr(images, "load_mask", lambda name: scenes[name][1].copy())
    monkeypatch.setattr(images, "ground_truth", lambda name: scenes[name][2])


def test_segmentation_table_counts_pixels_of_hand_built_scenes(hand_built_images):
    square, empty = metrics.segmentation_table()
    assert square == {
        "image": "square",
        "lighting": 1.0,
        "raw_px": 404,
        "marked_px": 400,
        "ball_px": 400,
        "precision": 0.75,
        "recall": 0.75,
        "iou": 0.6,
    }
    assert (empty["raw_px"], empty["marked_px"], empty["ball_px"], empty["lighting"]) == (
        0,
        0,
        0,
        0.5,
    )
    assert all(math.isnan(empty[key]) for key in ("precision", "recall", "iou"))


def test_centroid_table_of_hand_built_scenes(hand_built_images):
    square, empty = metrics.centroid_table()
    assert (square["found_x"], square["found_y"]) == (59.5, 49.5)
    assert (square["true_x"], square["true_y"]) == (64.5, 49.5)
    assert square["error_px"] == pytest.approx(5.0)
    assert square["true_bearing_deg"] == pytest.approx(math.degrees(0.1))
    # Column 59.5 on the Q1's 640x480 camera: fx = 240 / tan(24.4 deg), axis at column 319.5.
    fx = 240 / math.tan(math.radians(48.8 / 2))
    assert square["bearing_deg"] == pytest.approx(math.degrees(math.atan(260 / fx)))
    assert (
        math.isnan(empty["found_x"])
        and math.isnan(empty["error_px"])
        and math.isnan(empty["true_x"])
    )
    assert math.isnan(empty["bearing_deg"]) and empty["true_bearing_deg"] == pytest.approx(
        math.degrees(-0.2)
    )


def test_tables_cover_the_course_images():
    rows = metrics.segmentation_table()
    assert [row["image"] for row in rows] == images.names()
    assert [row["ball_px"] for row in rows] == [
        images.ground_truth(n).area_px for n in images.names()
    ]
    assert [row["image"] for row in metrics.centroid_table()] == images.names()


def test_print_table_aligns_and_prints_nan_as_dash(capsys):
    viz.print_table(
        [{"image": "a", "x": 1.0, "y": math.nan}, {"image": "bb", "x": -0.001, "y": 2.5}],
        float_format={"x": ".1f"},
    )
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["image", "x", "y"]
    assert lines[2].split() == ["a", "1.0", "-"] and lines[3].split() == ["bb", "0.0", "2.50"]
    assert len({len(line) for line in lines}) == 1


def test_mask_overlay_colours():
    image = np.full((4, 4, 3), 100, np.uint8)
    predicted, truth = np.zeros((4, 4), bool), np.zeros((4, 4), bool)
    predicted[0, 0] = truth[0, 0] = True
    predicted[1, 1] = True
    truth[2, 2] = True
    overlay = viz.mask_overlay(image, predicted, truth)
    assert tuple(overlay[0, 0]) == (0, 200, 0) and tuple(overlay[1, 1]) == (0, 0, 255)
    assert tuple(overlay[2, 2]) == (255, 80, 0) and tuple(overlay[3, 3]) == (50, 50, 50)


def test_figures_draw():
    for figure in (
        viz.loop_diagram(),
        viz.hue_wheel(),
        viz.show_images([images.load("test_ball"), images.load_mask("test_ball")], ["a", "b"]),
    ):
        assert figure.dpi == viz.DPI
        matplotlib.pyplot.close(figure)
    with pytest.raises(ValueError, match="titles"):
        viz.show_images([np.zeros((2, 2), np.uint8)], ["a", "b"])


def test_sensor_noise_has_the_asked_spread_and_is_seeded():
    grey = np.full((200, 200, 3), 128, np.uint8)
    noisy = metrics.add_sensor_noise(grey, 8.0, seed=3)
    assert noisy.dtype == np.uint8 and noisy.shape == grey.shape
    assert (noisy.astype(float) - 128).std() == pytest.approx(8.0, rel=0.03)
    assert np.array_equal(noisy, metrics.add_sensor_noise(grey, 8.0, seed=3))
    assert not np.array_equal(noisy, metrics.add_sensor_noise(grey, 8.0, seed=4))
    clean = metrics.add_sensor_noise(grey, 0)
    assert np.array_equal(clean, grey) and clean is not grey


def test_sensor_noise_rounds_to_the_nearest_grey_level():
    # Regression: values were truncated, a -0.5 grey-level bias. Zero-mean noise keeps the mean
    # (its standard error here is 8 / sqrt(120000) = 0.023), and noise far below half a grey
    # level (sigma 0.1: |noise| > 0.5 is a 5-sigma event) changes no pixel at all.
    grey = np.full((200, 200, 3), 128, np.uint8)
    assert metrics.add_sensor_noise(grey, 8.0, seed=3).mean() == pytest.approx(128, abs=0.1)
    np.testing.assert_array_equal(metrics.add_sensor_noise(grey, 0.1, seed=0), grey)


def test_sensor_noise_takes_numpy_scalars_and_names_bad_arguments():
    grey = np.full((20, 20, 3), 100, np.uint8)
    expected = metrics.add_sensor_noise(grey, 8.0, seed=1, correlation_px=1.0)
    np.testing.assert_array_equal(
        metrics.add_sensor_noise(
            grey, np.float32(8.0), seed=np.int64(1), correlation_px=np.float32(1.0)
        ),
        expected,
    )
    with pytest.raises(ValueError, match="sigma"):
        metrics.add_sensor_noise(grey, -1)
    with pytest.raises(TypeError, match="sigma"):
        metrics.add_sensor_noise(grey, "8")
    with pytest.raises(ValueError, match="correlation_px"):
        metrics.add_sensor_noise(grey, 1, correlation_px=float("nan"))
    with pytest.raises(TypeError, match="bgr"):
        metrics.add_sensor_noise(grey.astype(float), 1)


def test_correlated_noise_keeps_its_spread_and_varies_smoothly():
    grey = np.full((200, 200, 3), 128, np.uint8)
    white = metrics.add_sensor_noise(grey, 8.0, seed=0).astype(float) - 128
    smooth = metrics.add_sensor_noise(grey, 8.0, seed=0, correlation_px=1.5).astype(float) - 128
    assert smooth.std() == pytest.approx(8.0, rel=0.05)

    def neighbour_correlation(noise):
        return np.corrcoef(noise[:, :-1, 0].ravel(), noise[:, 1:, 0].ravel())[0, 1]

    assert abs(neighbour_correlation(white)) < 0.05 and neighbour_correlation(smooth) > 0.7
