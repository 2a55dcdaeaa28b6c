"""q1course.metrics (mask scores against hand counts) and q1course.viz (figures and tables draw)."""

import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from q1course import images, metrics, viz  # noqa: E402


def test_mask_scores_count_pixels():
    truth = np.zeros((10, 10), np.uint8)
    truth[0:4, 0:5] = 255            # 20 true pixels
    predicted = np.zeros((10, 10), bool)
    predicted[2:6, 0:5] = True       # 20 marked, 10 of them true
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
    assert math.isnan(nothing_marked.precision) and nothing_marked.recall == 0.0 and nothing_marked.iou == 0.0
    assert all(math.isnan(v) for v in _ratios(metrics.mask_scores(empty, empty)))


def test_mask_scores_reject_bad_masks():
    with pytest.raises(ValueError, match="same shape"):
        metrics.mask_scores(np.zeros((4, 4)), np.zeros((4, 5)))
    with pytest.raises(TypeError, match="predicted"):
        metrics.mask_scores([[0, 1]], np.zeros((1, 2)))
    with pytest.raises(ValueError, match="truth"):
        metrics.mask_scores(np.zeros((4, 4)), np.zeros((4, 4, 3)))


def test_segmentation_table_covers_every_image_and_matches_mask_scores():
    rows = metrics.segmentation_table()
    assert [row["image"] for row in rows] == images.names()
    for row in rows:
        assert row["ball_px"] == images.ground_truth(row["image"]).area_px
        if row["marked_px"] and row["ball_px"]:
            assert row["iou"] <= min(row["precision"], row["recall"])


def test_centroid_table_errors_are_distances_to_the_truth():
    for row in metrics.centroid_table():
        truth = images.ground_truth(row["image"])
        if truth.ball_visible and not math.isnan(row["found_x"]):
            assert row["error_px"] == pytest.approx(math.hypot(row["found_x"] - truth.centroid_x,
                                                               row["found_y"] - truth.centroid_y))
        else:
            assert math.isnan(row["error_px"])


def test_print_table_aligns_and_prints_nan_as_dash(capsys):
    viz.print_table([{"image": "a", "x": 1.0, "y": math.nan}, {"image": "bb", "x": -0.001, "y": 2.5}],
                    float_format={"x": ".1f"})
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
    for figure in (viz.loop_diagram(), viz.hue_wheel(),
                   viz.show_images([images.load("test_ball"), images.load_mask("test_ball")], ["a", "b"])):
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
    with pytest.raises(ValueError, match="sigma"):
        metrics.add_sensor_noise(grey, -1)
    with pytest.raises(ValueError, match="correlation_px"):
        metrics.add_sensor_noise(grey, 1, correlation_px=float("nan"))


def test_correlated_noise_keeps_its_spread_and_varies_smoothly():
    grey = np.full((200, 200, 3), 128, np.uint8)
    white = metrics.add_sensor_noise(grey, 8.0, seed=0).astype(float) - 128
    smooth = metrics.add_sensor_noise(grey, 8.0, seed=0, correlation_px=1.5).astype(float) - 128
    assert smooth.std() == pytest.approx(8.0, rel=0.05)

    def neighbour_correlation(noise):
        return np.corrcoef(noise[:, :-1, 0].ravel(), noise[:, 1:, 0].ravel())[0, 1]

    assert abs(neighbour_correlation(white)) < 0.05 and neighbour_correlation(smooth) > 0.7
