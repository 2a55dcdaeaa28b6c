"""Lesson 4's measurements set up what they promise."""

import math

import pytest

from q1course import camera, experiments
from q1course.loop import follow
from q1course.sim import World


@pytest.mark.parametrize("seed", range(4))
def test_step_response_on_a_distractor_world_keeps_the_props_around_the_ball(seed):
    with World(seed=seed, scenario="distractor", width=160, height=120) as w:
        step = experiments.step_response(w, math.radians(3), duration=0.1)
        half_fov = w.intrinsics.hfov / 2
        for name in ("orange_box", "magenta_box", "red_block"):
            x, y = w.data.body(name).xpos[:2]  # the robot started at the origin facing +x
            assert abs(math.atan2(y, x)) < half_fov, f"{name} is out of view of the step's robot"
        # The detector sees the ball, not a prop: the first frame's pixel is the ball's bearing.
        seen = camera.pixel_of_bearing(step.bearing[0], w.intrinsics)
        assert step.target_x[0] == pytest.approx(seen, abs=1.5)


def test_run_many_gives_the_episodes_of_a_fresh_world_per_seed():
    episodes = experiments.run_many(
        "moving", [3, 1], duration=1.0, width=80, height=60, latency_frames=1.3
    )
    assert [e.seed for e in episodes] == [3, 1]
    for episode in episodes:
        with World(seed=episode.seed, scenario="moving", width=80, height=60) as w:
            assert episode.same_as(follow(w, duration=1.0, latency_frames=1.3))
