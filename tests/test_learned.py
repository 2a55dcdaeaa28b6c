"""The learned detector: reproducible training, ONNX = scikit-learn, the contract, the scores."""

import cv2
import numpy as np
import onnxruntime as ort
import pytest
from skl2onnx import to_onnx

from q1course import data, learned, loop, randomize, sim, vision
from q1course.randomize import Conditions


@pytest.fixture(scope="module")
def small_frames():
    return list(data.frames(6, seed=2, width=160, height=120, splits="train"))


@pytest.fixture(scope="module")
def detector():
    return learned.load_detector()


def _scene(**conditions):
    """A 640x480 frame of given conditions and its ground-truth ball mask."""
    with sim.World(seed=5) as world:
        c = randomize.apply(world, Conditions(**conditions))
        return data.Frame(c.camera(world.render()), world.ball_mask(), {}, c, "test", 0)


def test_training_is_reproducible_for_a_seed(small_frames):
    kwargs = {"hidden": (6,), "samples_per_frame": 200, "max_iter": 5}
    a = learned.train(small_frames, seed=1, **kwargs)
    assert a == learned.train(small_frames, seed=1, **kwargs)
    assert a != learned.train(small_frames, seed=2, **kwargs)


def test_onnx_model_computes_what_scikit_learn_does(small_frames):
    X, y = learned.training_pixels(small_frames, 200, seed=0)
    model = learned._fit(X, y, seed=0, hidden=(6,), max_iter=5)
    onx = to_onnx(model, X[:1], options={id(model[-1]): {"zipmap": False}}, target_opset=17)
    session = ort.InferenceSession(onx.SerializeToString(), providers=["CPUExecutionProvider"])
    _, prob = session.run(None, {session.get_inputs()[0].name: X})
    assert np.allclose(prob, model.predict_proba(X), atol=1e-4)


def test_features_have_one_row_per_working_pixel():
    f = learned.features(np.zeros((480, 640, 3), np.uint8))
    assert f.shape == (240 * 180, len(learned.FEATURES)) and f.dtype == np.float32
    assert learned.features(np.zeros((60, 80, 3), np.uint8)).shape == (
        80 * 60,
        len(learned.FEATURES),
    )


def test_shipped_model_is_small_and_loads(detector):
    assert 0 < learned.MODEL_PATH.stat().st_size < 3_000_000
    bgr = _scene().bgr
    mask = detector.mask(bgr)
    assert mask.shape == bgr.shape[:2] and mask.dtype == np.uint8
    assert set(np.unique(mask)) <= {0, 255}


def test_agrees_with_the_article_in_the_articles_light(detector):
    frame = _scene(ball_distance=1.2)
    ours, article = detector.find_target(frame.bgr), vision.find_target(frame.bgr)
    assert isinstance(ours, vision.Target)
    truth = frame.ball_centroid
    for found in (ours, article):  # both within 3 px of the segmentation's centroid
        assert np.hypot(found.x - truth[0], found.y - truth[1]) < 3
    assert learned.iou(detector.mask(frame.bgr), frame.ball) > 0.7


@pytest.mark.parametrize(
    "conditions",
    [
        {"colour_temperature": 2200, "intensity": 0.3},  # dim tungsten
        {"light": "back_light"},
        {"haze": 0.45, "exposure": 1.8},
    ],
)
def test_finds_the_ball_where_the_article_fails(detector, conditions):
    frame = _scene(ball_distance=1.0, **conditions)
    truth = frame.ball_centroid
    ours = detector.find_target(frame.bgr)
    assert ours is not None and np.hypot(ours.x - truth[0], ours.y - truth[1]) <= 8
    article = vision.find_target(frame.bgr)
    assert (
        article is None
        or np.hypot(article.x - truth[0], article.y - truth[1]) > 8
        or learned.iou(learned.ArticleDetector().mask(frame.bgr), frame.ball) < 0.5
    )


def test_reports_nothing_without_a_ball(detector):
    frame = _scene(ball_present=False, colour_temperature=3000)
    assert frame.ball_area == 0 and detector.find_target(frame.bgr) is None


def test_runs_the_closed_loop(detector):
    with sim.World(seed=1, width=320, height=240) as world:
        start = world.ball_distance()
        episode = loop.follow(world, detector=detector, duration=3.0)
        assert world.ball_distance() < start - 0.1
    assert episode is not None


def test_iou_matches_a_closed_form():
    a = np.zeros((10, 10), np.uint8)
    b = np.zeros((10, 10), np.uint8)
    a[0:4, 0:4], b[2:6, 2:6] = 255, 255  # 16 + 16 px overlapping in 4
    assert learned.iou(a, b) == pytest.approx(4 / 28)
    assert learned.iou(a, a) == 1.0 and learned.iou(a * 0, b * 0) == 1.0
    with pytest.raises(ValueError, match="same shape"):
        learned.iou(a, np.zeros((5, 5), np.uint8))


class _Oracle:
    """Reports the true centroid and mask: a perfect detector."""

    def __init__(self, frames):
        self._by_id = {id(f.bgr): f for f in frames}

    def mask(self, bgr):
        return self._by_id[id(bgr)].ball

    def find_target(self, bgr):
        f = self._by_id[id(bgr)]
        c = f.ball_centroid
        return None if c is None else vision.Target(c[0], c[1], f.ball_area)


def test_evaluate_scores_a_perfect_and_a_blind_detector(small_frames):
    perfect = learned.evaluate(_Oracle(small_frames), small_frames, min_visible=1)
    assert perfect.hit_rate == 1 and perfect.iou == 1 and perfect.median_error == 0
    assert perfect.n_visible + perfect.n_empty == len(small_frames)

    class Blind:
        def mask(self, bgr):
            return np.zeros(bgr.shape[:2], np.uint8)

        def find_target(self, bgr):
            return None

    blind = learned.evaluate(Blind(), small_frames, min_visible=1)
    assert blind.recall == 0 and blind.iou == 0
    assert blind.n_empty == 0 or blind.false_alarm_rate == 0


def test_bad_inputs_get_clear_errors(tmp_path, detector):
    with pytest.raises(FileNotFoundError, match="data train"):
        learned.load_detector(tmp_path / "none.onnx")
    with pytest.raises(ValueError, match="grayscale"):
        detector.find_target(np.zeros((48, 64), np.uint8))
    with pytest.raises(TypeError, match="threads must be an int"):
        learned.load_detector(threads="2")
    with pytest.raises(ValueError, match="threads must be an int >= 1"):
        learned.load_detector(threads=0)
    with pytest.raises(TypeError, match="shape_check must be True or False"):
        learned.LearnedDetector(shape_check="no")
    with pytest.raises(TypeError, match="contour must be a contour"):
        learned.plausible_ball(None, (100, 100))
    with pytest.raises(ValueError, match="contour must be int32"):
        learned.plausible_ball(np.zeros((4, 1, 2), np.float32), (100, 100))
    with pytest.raises(TypeError, match="shape must be the mask's"):
        learned.plausible_ball(np.zeros((4, 1, 2), np.int32), 100)
    with pytest.raises(TypeError, match="detector must have find_target"):
        learned.evaluate(vision.find_target, [])
    with pytest.raises(TypeError, match="frames must hold data.Frame"):
        learned.evaluate(detector, [np.zeros((4, 4, 3), np.uint8)])
    with pytest.raises(ValueError, match="tolerance must be > 0"):
        learned.evaluate(detector, [], tolerance=-1)
    with pytest.raises(ValueError, match="not a loadable ONNX model"):
        learned.LearnedDetector(b"not a model")
    X, y = np.random.default_rng(0).random((600, 3), np.float32), np.arange(600) % 2
    three = learned._fit(X, y, seed=0, hidden=(2,), max_iter=2)
    onx = to_onnx(three, X[:1], options={id(three[-1]): {"zipmap": False}}, target_opset=17)
    with pytest.raises(ValueError, match="takes 3 features per pixel"):
        learned.LearnedDetector(onx.SerializeToString())


def test_data_loop_records_true_failures_and_retrains(small_frames):
    kwargs = {"hidden": (6,), "samples_per_frame": 200, "max_iter": 5}
    model, history = learned.data_loop(
        small_frames,
        rounds=1,
        episodes=1,
        seed=3,
        duration=2.0,
        camera_hz=5.0,
        per_episode=5,
        width=160,
        height=120,
        **kwargs,
    )
    assert [r.round for r in history] == [0, 1]
    assert all(r.frames == 10 for r in history)  # 2 s at 5 Hz
    assert history[0].training_frames == len(small_frames)
    added = history[1].training_frames - len(small_frames)
    assert 0 <= added <= 5
    assert isinstance(model, bytes)
    assert added == 0 or model != learned.train(small_frames, 3, **kwargs)  # retrained on more


def _contour(mask):
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    (contour,) = contours
    return contour


def _disc(shape=(180, 240), center=(120, 90), radius=30):
    mask = np.zeros(shape, np.uint8)
    cv2.circle(mask, center, radius, 255, -1)
    return mask


def test_a_disc_and_a_cut_disc_look_like_the_ball():
    shape = (180, 240)
    disc = _disc()
    assert learned.plausible_ball(_contour(disc), shape)
    for cut in (100, 120, 135):  # an occluder's vertical edge leaves 83 %, 50 %, 25 % of the width
        hidden = disc.copy()
        hidden[:, :cut] = 0
        assert learned.plausible_ball(_contour(hidden), shape), cut
    near = _disc(center=(120, 160), radius=140)  # close up: cut by three sides of the image
    assert learned.plausible_ball(_contour(near), shape)
    far = _disc(radius=4)  # too small to judge: passes
    assert learned.plausible_ball(_contour(far), shape)


def test_a_blank_or_dark_frame_is_not_a_ball(detector):
    # The pixel classifier marked every pixel of a uniform frame; the blob was the whole image.
    for colour in ((0, 0, 0), (30, 30, 30), (20, 20, 200)):
        assert detector.find_target(np.full((240, 320, 3), colour, np.uint8)) is None
    whole = np.full((180, 240), 255, np.uint8)
    assert not learned.plausible_ball(_contour(whole), whole.shape)


def test_boxes_walls_and_floors_do_not():
    shape = (180, 240)
    box = np.zeros(shape, np.uint8)
    box[60:100, 100:140] = 255  # a box's face fills its bounding box
    wall = np.zeros(shape, np.uint8)
    wall[40:90, 30:200] = 255  # wide, straight-topped
    floor = np.zeros(shape, np.uint8)
    floor[100:, :] = 255  # the lower part of the image
    for mask in (box, wall, floor):
        assert not learned.plausible_ball(_contour(mask), shape)


class _Given(learned.LearnedDetector):
    """The learned detector's blob stage on a given working-resolution mask (no network)."""

    def __init__(self, small, **options):
        super().__init__(**options)
        self.small = small

    def _small_mask(self, bgr):
        return self.small


def test_find_target_skips_a_larger_blob_that_is_not_ball_shaped():
    small = _disc(center=(60, 130), radius=12)  # the ball, centre (60, 130) at 240x180
    small[20:70, 110:230] = 255  # a wall patch, ten times its area
    frame = np.zeros((480, 640, 3), np.uint8)
    checked = _Given(small).find_target(frame)
    unchecked = _Given(small, shape_check=False).find_target(frame)
    scale = 640 / 240
    assert checked.x == pytest.approx((60 + 0.5) * scale - 0.5, abs=0.1)
    assert checked.y == pytest.approx((130 + 0.5) * scale - 0.5, abs=0.1)
    assert unchecked.x > 110 * scale and unchecked.y < 70 * scale  # the article's rule: largest


def test_the_loops_recorder_judges_frames_by_the_ground_truth(detector):
    class Blind:
        def find_target(self, bgr):
            return None

    with sim.World(seed=5) as world:
        conditions = randomize.apply(world, Conditions(ball_distance=1.0))
        labeller = data.Labeller(world)
        blind = learned._Recorder(labeller, Blind(), conditions)
        seeing = learned._Recorder(labeller, detector, conditions)
        for recorder in (blind, seeing):
            recorder(world.render())
        assert len(blind.failures) == 1 and not seeing.failures  # the ball is in plain view
        assert np.array_equal(blind.failures[0].ball, world.ball_mask())
        labeller.close()
