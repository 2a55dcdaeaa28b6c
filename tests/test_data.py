"""The synthetic data set: exact labels, COCO that pycocotools reads back, fixed splits."""

import json

import cv2
import numpy as np
import pytest
from pycocotools import mask as coco_mask
from pycocotools.coco import COCO

from q1course import data, randomize
from q1course.sim import World

N, SEED = 14, 4


@pytest.fixture(scope="module")
def frames():
    return list(data.frames(N, SEED, width=160, height=120))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, frames):
    out = tmp_path_factory.mktemp("ds")
    paths = data.generate(N, SEED, out, width=160, height=120)
    return out, paths


def test_labels_are_the_simulators_ground_truth(frames):
    # Rebuild frame 0's scene by hand and ask sim.World's own segmentation for the ball.
    rng = np.random.default_rng([SEED, 0])
    with World(seed=int(rng.integers(2**31)), width=160, height=120) as world:
        split = "test" if frames[0].split == "test" else "train"
        conditions = randomize.randomize(world, rng, split=split, ball_present=rng.random() >= 0.2)
        assert conditions == frames[0].conditions
        assert np.array_equal(world.ball_mask(), frames[0].ball)
        assert np.array_equal(conditions.camera(world.render()), frames[0].bgr)


def test_frames_are_seeded_and_hold_balls_props_and_empty_scenes(frames):
    again = next(data.frames(1, SEED, width=160, height=120))
    assert np.array_equal(again.bgr, frames[0].bgr)
    assert any(f.ball_area > 0 for f in frames) and any(f.ball_area == 0 for f in frames)
    assert any(f.distractors for f in frames)
    for f in frames:  # a prop's pixels are never the ball's
        for mask in f.distractors.values():
            assert not np.any((mask > 0) & (f.ball > 0))


def test_splits_are_fixed_and_test_holds_the_held_out_light(frames):
    splits = [f.split for f in frames]
    assert splits == [f.split for f in data.frames(N, SEED, width=160, height=120)][:N]
    assert splits.count("train") == round(0.7 * N)
    assert splits.count("test") == N - round(0.7 * N) - round(0.15 * N)
    low, high = randomize.HELD_OUT["colour_temperature"]
    for f in frames:
        held_out = low <= f.conditions.colour_temperature <= high
        assert held_out == (f.split == "test")


def test_coco_files_read_back_with_pycocotools(dataset, frames):
    out, paths = dataset
    ids = []
    for split, path in paths.items():
        coco = COCO(str(path))
        ids += coco.getImgIds()
        assert {c["name"] for c in coco.loadCats(coco.getCatIds())} == {"ball", "distractor"}
        for image_id in coco.getImgIds():
            frame = frames[image_id]
            assert frame.split == split
            info = coco.loadImgs(image_id)[0]
            png = cv2.imread(str(out / info["file_name"]))
            assert np.array_equal(png, frame.bgr)  # PNG is lossless
            anns = coco.loadAnns(coco.getAnnIds(imgIds=image_id))
            balls = [a for a in anns if a["category_id"] == 1]
            assert len(balls) == (1 if frame.ball_area else 0)
            assert len(anns) - len(balls) == len(frame.distractors)
            for ann in balls:
                assert np.array_equal(coco.annToMask(ann) * 255, frame.ball)
                assert ann["area"] == frame.ball_area
                x, y, w, h = ann["bbox"]
                ys, xs = np.nonzero(frame.ball)
                box = (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1)
                assert (x, y, w, h) == box
            assert info["conditions"] == frame.conditions.to_dict()
    assert sorted(ids) == list(range(N))


def test_load_round_trips(dataset, frames):
    out, _ = dataset
    back = data.load(out, "train")
    assert back and all(f.split == "train" for f in back)
    for f in back:
        original = frames[f.index]
        assert np.array_equal(f.bgr, original.bgr) and np.array_equal(f.ball, original.ball)
        assert f.conditions == original.conditions
        assert len(f.distractors) == len(original.distractors)


def test_rle_is_standard_coco(dataset):
    _, paths = dataset
    ann = next(a for a in json.loads(paths["train"].read_text())["annotations"])
    assert set(ann["segmentation"]) == {"size", "counts"}
    assert isinstance(ann["segmentation"]["counts"], str)
    decoded = coco_mask.decode(
        {"size": ann["segmentation"]["size"], "counts": ann["segmentation"]["counts"].encode()}
    )
    assert decoded.sum() == ann["area"]


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="n must be"):
        next(data.frames(0))
    with pytest.raises(ValueError, match="splits"):
        next(data.frames(1, splits="dev"))
    with pytest.raises(FileNotFoundError, match="data.generate"):
        data.load(tmp_path, "train")
    with pytest.raises(ValueError, match="chance"):
        data.generate(2, 0, tmp_path / "out", chance=-0.1)
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_the_command_line_refuses_bad_values_without_a_traceback(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        data.main(["generate", str(tmp_path / "out"), "-n", "2", "--chance", "2"])
    assert stop.value.code == 2
    assert "chance must be >= 0.0 and <= 1.0, got 2.0" in capsys.readouterr().err


def test_ball_contrast_is_the_colour_distance_to_a_ring_around_the_ball():
    bgr = np.full((60, 80, 3), (40, 50, 60), np.uint8)
    ball = np.zeros((60, 80), np.uint8)
    cv2.circle(ball, (40, 30), 8, 255, -1)
    bgr[ball > 0] = (43, 54, 72)  # 3, 4 and 12 levels brighter: sqrt(9 + 16 + 144) = 13
    bgr[:2, :] = 255  # far from the ball: outside the ring, so no effect
    frame = data.Frame(bgr, ball, {}, None, "test", 0)
    assert frame.ball_contrast == pytest.approx(13.0)
    empty = data.Frame(bgr, np.zeros_like(ball), {}, None, "test", 0)
    assert empty.ball_contrast == 0.0
