"""The committed test images are what the world renders, and their ground truth is their masks'."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from q1course import images
from q1course.sim import World

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def render_images():
    spec = importlib.util.spec_from_file_location(
        "render_images", ROOT / "assets" / "render_images.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_scene_listed_has_its_files():
    expected = {
        "test_ball",
        "near",
        "far",
        "left",
        "right",
        "half_out",
        "dim",
        "bright",
        "second_red",
        "orange",
        "magenta",
        "occluded",
        "no_ball",
    }
    assert set(images.names()) == expected
    for name in expected:
        assert images.load(name).shape == (480, 640, 3)
        assert images.load_mask(name).shape == (480, 640)


@pytest.mark.parametrize("name", ["test_ball", "half_out", "occluded", "no_ball"])
def test_committed_images_are_reproduced_by_the_script(render_images, name):
    with World(seed=0) as world:
        world.place_robot(*render_images.ROBOT)
        camera_xy = world.data.cam_xpos[world.model.camera("q1_camera").id][:2].copy()
        _, ball, lighting, props = render_images.scenes(camera_xy)[name]
        image, mask = render_images.render_scene(world, ball, lighting, props)
    np.testing.assert_array_equal(mask, images.load_mask(name))
    # Software rendering is deterministic here; allow a little for another Mesa build elsewhere.
    differing = np.mean(np.any(image != images.load(name), axis=2))
    assert differing < 0.001


@pytest.mark.parametrize("name", images.names())
def test_ground_truth_is_the_centroid_and_area_of_the_mask(name):
    truth, mask = images.ground_truth(name), images.load_mask(name)
    rows, cols = np.nonzero(mask)
    assert truth.area_px == len(rows)
    assert truth.ball_visible == (len(rows) > 0)
    if truth.ball_visible:
        assert truth.centroid_x == pytest.approx(cols.mean())
        assert truth.centroid_y == pytest.approx(rows.mean())


def test_scenes_are_what_their_names_say():
    truth = {name: images.ground_truth(name) for name in images.names()}
    assert truth["near"].area_px > 5 * truth["test_ball"].area_px > 25 * truth["far"].area_px
    assert truth["left"].centroid_x < 320 < truth["right"].centroid_x
    assert truth["half_out"].centroid_x > 600
    assert truth["occluded"].area_px < 0.6 * truth["test_ball"].area_px
    assert truth["dim"].area_px == truth["bright"].area_px == truth["test_ball"].area_px
    assert truth["dim"].lighting < 1 < truth["bright"].lighting
    assert not truth["no_ball"].ball_visible


def test_unknown_image_names_are_refused():
    with pytest.raises(ValueError, match="name must be one of"):
        images.load("banana")
