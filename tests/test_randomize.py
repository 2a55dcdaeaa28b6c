"""Randomised worlds: seeded draws, each factor alone, held-out conditions, what the camera sees."""

import dataclasses

import numpy as np
import pytest

from q1course import randomize
from q1course.randomize import FACTORS, HELD_OUT, Conditions
from q1course.sim import World


@pytest.fixture(scope="module")
def world():
    with World(seed=0, width=160, height=120) as w:
        yield w


def _show(world, conditions, seed=3):
    world.reset(seed)
    randomize.apply(world, conditions)
    return conditions.camera(world.render()), world.ball_mask()


def test_draws_are_seeded():
    a = randomize.draw(np.random.default_rng(5))
    assert a == randomize.draw(np.random.default_rng(5))
    assert a != randomize.draw(np.random.default_rng(6))


@pytest.mark.parametrize("factor", FACTORS)
def test_each_factor_alone_changes_only_its_own_fields(factor):
    own = {
        "light_colour": {"colour_temperature"},
        "intensity": {"intensity"},
        "light_direction": {"light"},
        "haze": {"haze"},
        "materials": {"floor", "wall"},
        "ball_shade": {"ball_rgb"},
        "distractors": {"distractors"},
        "occlusion": {"occlusion"},
        "camera": {"noise", "exposure"},
    }[factor]
    ever_changed = set()
    for seed in range(6):
        base = dataclasses.asdict(randomize.draw(np.random.default_rng(seed), factors=()))
        alone = dataclasses.asdict(randomize.draw(np.random.default_rng(seed), factors=(factor,)))
        changed = {k for k in base if base[k] != alone[k]}
        assert changed <= own
        ever_changed |= changed
        # Placement does not depend on which factors are on.
        assert (alone["ball_distance"], alone["seed"]) == (base["ball_distance"], base["seed"])
    assert ever_changed


def test_test_split_holds_the_held_out_conditions_and_train_never_draws_them():
    low, high = HELD_OUT["colour_temperature"]
    train = [randomize.draw(np.random.default_rng(i)) for i in range(150)]
    test = [randomize.draw(np.random.default_rng(i), split="test") for i in range(150)]
    assert all(c.colour_temperature > high and c.floor != HELD_OUT["floor"] for c in train)
    assert all(low <= c.colour_temperature <= high for c in test)
    assert 0.3 < np.mean([c.floor == HELD_OUT["floor"] for c in test]) < 0.7


def test_chance_switches_each_factor_on_that_often_and_keeps_its_values():
    default = dataclasses.asdict(Conditions())
    fields = {"intensity": "intensity", "haze": "haze", "occlusion": "occlusion", "camera": "noise"}
    on = {factor: 0 for factor in fields}
    n = 400
    for seed in range(n):
        full = randomize.draw(np.random.default_rng(seed))
        mixed = dataclasses.asdict(randomize.draw(np.random.default_rng(seed), chance=0.5))
        for factor, field in fields.items():
            # Either the factor's drawn value (the same as with every factor on) or the default.
            assert mixed[field] in (getattr(full, field), default[field])
            on[factor] += mixed[field] != default[field]
    for factor, count in on.items():  # binomial(400, 0.5): 4.5 standard deviations is 155..245
        assert 155 < count < 245, (factor, count)
    none = randomize.draw(np.random.default_rng(1), chance=0.0)
    assert dataclasses.replace(none, ball_distance=1.5, ball_bearing=0.0, seed=0) == Conditions()
    low, high = HELD_OUT["colour_temperature"]
    tests = [randomize.draw(np.random.default_rng(i), split="test", chance=0.0) for i in range(20)]
    assert all(low <= c.colour_temperature <= high for c in tests)  # the held-out light, always
    with pytest.raises(ValueError, match="chance"):
        randomize.draw(np.random.default_rng(0), chance=1.5)


def test_colour_temperature_matches_the_black_body_order():
    warm, white, cool = (randomize.colour_of_temperature(k) for k in (2200, 6600, 10000))
    assert warm[0] == 1 and warm[0] > warm[1] > warm[2]  # tungsten: red > green > blue
    assert np.allclose(white, 1, atol=0.02)  # ~6600 K is white in this fit
    assert cool[2] == 1 and cool[0] < cool[2]  # cool LED: blue strongest


def test_warm_light_tints_the_rendered_image(world):
    warm, _ = _show(world, Conditions(colour_temperature=2200))
    cool, _ = _show(world, Conditions(colour_temperature=10000))

    def red_over_blue(img):
        return img[..., 2].mean() / max(img[..., 0].mean(), 1)

    assert red_over_blue(warm) > 1.5 * red_over_blue(cool)


def test_defaults_restore_the_unrandomised_world(world):
    with World(seed=0, width=160, height=120) as fresh:
        fresh.reset(3)
        plain = fresh.render()
        randomize.apply(fresh, randomize.draw(np.random.default_rng(2)))  # everything on
        image, _ = _show(fresh, Conditions(ball_distance=1.0), seed=3)
        untouched = World(seed=3, width=160, height=120)
        with untouched:
            randomize.apply(untouched, Conditions(ball_distance=1.0))
            assert np.array_equal(image, untouched.render())
        assert plain.shape == image.shape


def test_absent_ball_is_out_of_view_and_present_ball_in_it(world):
    _, present = _show(world, Conditions(ball_distance=1.0))
    _, absent = _show(world, Conditions(ball_present=False))
    assert present.any() and not absent.any()


def test_occlusion_hides_the_drawn_fraction_of_the_ball(world):
    areas = [
        np.count_nonzero(_show(world, Conditions(ball_distance=0.8, occlusion=f))[1])
        for f in (0.0, 0.3, 0.6)
    ]
    assert areas[0] > areas[1] > areas[2] > 0
    assert 0.25 < areas[2] / areas[0] < 0.65  # 60 % of the width: about half the disc's area


def test_camera_effects_are_seeded_and_haze_lowers_contrast(world):
    clear, _ = _show(world, Conditions())
    hazy = Conditions(haze=0.5).camera(clear)
    assert hazy.std() < 0.7 * clear.std()
    noisy = Conditions(noise=8.0, seed=4)
    assert np.array_equal(noisy.camera(clear), noisy.camera(clear))
    residual = noisy.camera(clear).astype(float) - clear
    assert 6 < residual[clear.min(axis=2) > 30].std() < 9  # sigma 8, less where it clips


def test_bad_arguments_get_clear_errors(world):
    with pytest.raises(ValueError, match="factors"):
        randomize.draw(np.random.default_rng(0), factors=("rain",))
    with pytest.raises(TypeError, match="rng"):
        randomize.draw(0)
    with pytest.raises(ValueError, match="split"):
        randomize.draw(np.random.default_rng(0), split="dev")
    with pytest.raises(ValueError, match="overrides"):
        randomize.randomize(world, np.random.default_rng(0), colour="red")
