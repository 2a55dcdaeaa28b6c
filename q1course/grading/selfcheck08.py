"""Self-checks of exercise 08 (the safety layer), run by the student on *public* streams.

Each ``check_*(drive)`` plays a short command stream through the student's layer (through the
notebook's given ``drive(settings)``), prints what was given, what came back, and whether each
rule held, then one verdict line. The grader's streams and fault runs are different ones. A check
never raises: an exception from the student's code is reported as such.
"""

import itertools
import math

from q1course.controller import Twist

_SETTINGS = {
    "max_linear": 0.2,
    "max_angular": 1.0,
    "max_linear_accel": 0.5,
    "max_angular_accel": 4.0,
    "timeout": 0.3,
}
_EPS = 1e-9


def _play(drive, settings, events):
    """Outputs ``[(t, v, w)]`` of every step event; raises what the student's code raises."""
    handle = drive(dict(settings))
    outputs = []
    for kind, command, t in events:
        result = handle(kind, None if command is None else Twist(*command), t)
        if kind == "step":
            v, w = float(result.linear_x), float(result.angular_z)
            outputs.append((t, v, w))
    return outputs


def _report(title, given, drive, settings, events, rules):
    """Play the stream, print given / returned / each rule, and a verdict."""
    print(f"{title}\n  given:    {given}")
    try:
        outputs = _play(drive, settings, events)
    except NotImplementedError:
        print(
            "  returned: nothing yet - SafetyLayer raises NotImplementedError (write it above)\n"
            "  ✗ not done"
        )
        return
    except Exception as error:  # noqa: BLE001 - the student's own check: report whatever it is
        print(f"  returned: raised {type(error).__name__}: {error}\n  ✗ fix the error first")
        return
    shown = ", ".join(f"{v:.3f}/{w:+.2f}" for _, v, w in outputs[:8])
    print(f"  returned: {len(outputs)} steps; linear_x/angular_z of the first ones: {shown} ...")
    ok = True
    for text, rule in rules:
        try:
            held = bool(rule(outputs))
        except Exception:  # noqa: BLE001 - a malformed output breaks the rule, not the check
            held = False
        ok &= held
        print(f"  {'✓' if held else '✗'} {text}")
    print("  ✓ all public checks passed" if ok else "  ✗ some checks failed: see above")


def _steps(times, commands):
    return [("step", command, t) for t, command in zip(times, commands)]


def _within(settings):
    def rule(outputs):
        return all(
            abs(v) <= settings["max_linear"] + _EPS and abs(w) <= settings["max_angular"] + _EPS
            for _, v, w in outputs
        )

    return rule


def _bounded(settings):
    def rule(outputs):
        return all(
            abs(b[1] - a[1]) <= settings["max_linear_accel"] * (b[0] - a[0]) + _EPS
            and abs(b[2] - a[2]) <= settings["max_angular_accel"] * (b[0] - a[0]) + _EPS
            for a, b in itertools.pairwise(outputs)
        )

    return rule


def check_clamp(drive):
    """Commands far beyond the limits, with ramps fast enough to reach them in one step."""
    settings = dict(_SETTINGS, max_linear_accel=100.0, max_angular_accel=100.0)
    events = _steps([0.1 * k for k in range(6)], [(0.6, 3.0)] * 3 + [(-0.5, -0.4)] * 3)
    _report(
        "SafetyLayer: clamp",
        "limits 0.2 m/s, 1.0 rad/s; commands (0.6, 3.0) x3 then (-0.5, -0.4) x3 every 0.1 s",
        drive,
        settings,
        events,
        [
            ("first step at rest (dt = 0)", lambda o: (o[0][1], o[0][2]) == (0.0, 0.0)),
            ("every output within ±0.2 m/s and ±1.0 rad/s", _within(settings)),
            (
                "holds (0.2, 1.0) once reached",
                lambda o: all(math.isclose(v, 0.2) and math.isclose(w, 1.0) for _, v, w in o[1:3]),
            ),
            (
                "then (-0.2, -0.4): clamped where needed, passed where not",
                lambda o: all(math.isclose(v, -0.2) and math.isclose(w, -0.4) for _, v, w in o[4:]),
            ),
        ],
    )


def check_acceleration(drive):
    """From rest to full speed, then a reversal, at 10 frames per second."""
    events = _steps([0.1 * k for k in range(12)], [(0.2, 1.0)] * 7 + [(0.2, -1.0)] * 5)
    _report(
        "SafetyLayer: acceleration limit",
        "accel limits 0.5 m/s² and 4 rad/s²; command (0.2, 1.0) x7 then (0.2, -1.0) x5 every 0.1 s",
        drive,
        _SETTINGS,
        events,
        [
            ("no change larger than accel x dt between steps", _bounded(_SETTINGS)),
            ("not at full speed on the second step", lambda o: o[1][1] < 0.2 - _EPS),
            ("reaches 0.2 m/s eventually", lambda o: math.isclose(o[6][1], 0.2)),
            ("turns the other way gradually", lambda o: -1.0 + _EPS < o[8][2] < 1.0 - _EPS),
        ],
    )


def check_watchdog(drive):
    """Commands for 0.6 s, a short gap, then none at all."""
    commands = [(0.2, 0.5)] * 7 + [None] * 2 + [(0.2, 0.5)] * 3 + [None] * 12
    events = _steps([0.1 * k for k in range(len(commands))], commands)

    def short_gap_keeps_going(outputs):
        return all(math.isclose(v, 0.2) for _, v, _ in outputs[7:12])

    def ramps_to_rest(outputs):
        tail = [v for _, v, _ in outputs[12:]]
        falling = all(b <= a + _EPS for a, b in itertools.pairwise(tail))
        return tail[-1] == 0.0 and falling and 0 < tail[3]

    _report(
        "SafetyLayer: watchdog",
        "timeout 0.3 s; (0.2, 0.5) for 0.6 s, a 0.2 s gap, 0.3 s more, then nothing",
        drive,
        _SETTINGS,
        events,
        [
            ("a gap shorter than the timeout changes nothing", short_gap_keeps_going),
            ("no change larger than accel x dt between steps", _bounded(_SETTINGS)),
            ("after the timeout: ramps down (no jump) and ends at rest", ramps_to_rest),
        ],
    )


def check_estop(drive):
    """An e-stop while driving, commands that keep coming, then a reset."""
    go = (0.2, 0.0)
    events = (
        _steps([0.1 * k for k in range(6)], [go] * 6)
        + [("estop", None, 0.55)]
        + _steps([0.6, 0.7, 0.8], [go] * 3)
        + [("reset", None, 0.85)]
        + _steps([0.9, 1.0, 1.1], [go] * 3)
    )
    _report(
        "SafetyLayer: e-stop",
        "(0.2, 0) every 0.1 s; estop() at 0.55 s, commands go on; reset() at 0.85 s",
        drive,
        _SETTINGS,
        events,
        [
            (
                "zero at once after estop(), whatever is commanded",
                lambda o: all((v, w) == (0.0, 0.0) for _, v, w in o[6:9]),
            ),
            (
                "after reset(): starts from rest, ramping up",
                lambda o: o[9][1] == 0.0 and 0 < o[11][1] < 0.2,
            ),
        ],
    )


def check_in_the_loop(drive):
    """A short run in the simulator: the detector dies after 1.5 s; does the robot stop?"""
    from q1course import faults, loop, sim
    from q1course.controller import PController

    class _Layer:
        def reset(self):
            self.handle = drive(dict(_SETTINGS))

        def step(self, command, t):
            return self.handle("step", command, t)

    print(
        "SafetyLayer in the loop\n  given:    static ball, seed 5, 320x240 at 15 Hz; the "
        "detector dies at 1.5 s; 3.5 s in all"
    )
    controller = faults.Silence(
        PController(kp=0.02, image_width=320, center_tolerance=15), 1.5, math.inf, camera_hz=15
    )
    try:
        with sim.World(seed=5, width=320, height=240) as world:
            episode = loop.follow(
                world, controller=controller, duration=3.5, camera_hz=15, safety=_Layer()
            )
    except NotImplementedError:
        print("  returned: nothing yet - SafetyLayer raises NotImplementedError\n  ✗ not done")
        return
    except Exception as error:  # noqa: BLE001 - the student's own check: report whatever it is
        print(f"  returned: raised {type(error).__name__}: {error}\n  ✗ fix the error first")
        return
    t = episode.time - episode.time[0]
    moving = bool(any(episode.linear_x[t < 1.5] > 0))
    stopped = bool(all(episode.linear_x[t > 2.7] == 0) and all(episode.angular_z[t > 2.7] == 0))
    print(
        f"  returned: drove {100 * (episode.distance[0] - episode.distance[-1]):.0f} cm towards "
        f"the ball; last command {episode.linear_x[-1]:.3f} m/s"
    )
    print(f"  {'✓' if moving else '✗'} drives while commands come")
    print(f"  {'✓' if stopped else '✗'} stands still from 1.2 s after the detector died")
    print("  ✓ all public checks passed" if moving and stopped else "  ✗ some checks failed")
