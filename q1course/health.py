"""Health topics: what the Q1's driver board would publish for a dashboard, from the simulation.

The article: publish health (battery voltage, motor temperature) so a dashboard can show it. The
simulated Q1 has no battery or thermistor, so :class:`HealthMonitor` computes them from what
MuJoCo does know, each frame: the wheel motors' torque (``data.actuator_force``, N m) and speed.

* **effort** — each motor's torque as a share of its limit (``forcerange``): 100 % is a stalled
  or saturated motor (pushing a wall, a ball it cannot move);
* **motor temperature** — a first-order thermal model heated by the copper loss ``I² R`` with
  ``I = torque / k_t`` (:data:`MOTOR`: a small geared DC motor);
* **battery voltage** — a 2-cell Li-ion pack: open-circuit voltage falling linearly with the charge
  drawn, minus the internal resistance's drop, the current being the motors' plus the board's;
* **tilt** — the angle of the robot's up axis from vertical, as its IMU would report it.

The monitor logs a WARNING (``q1course.health``) when a motor has been at full effort for a
second, the tilt passes 20°, or the battery falls below 7.0 V.
"""

import logging
import math
from dataclasses import dataclass

import numpy as np

_log = logging.getLogger(__name__)
_log.addHandler(logging.NullHandler())  # silent unless the application configures logging

MOTOR = {
    "torque_constant": 0.1,
    "resistance": 2.0,
    "thermal_resistance": 20.0,
    "heat_capacity": 10.0,
    "ambient": 25.0,
}
"""The thermal model's motor: N m per A (at the wheel, gearbox included), ohm, K/W, J/K, °C."""
BATTERY = {"full": 8.4, "empty": 6.4, "capacity_ah": 2.0, "resistance": 0.15, "board_current": 0.6}
"""The battery: volts full and empty, amp-hours, internal ohms, and the compute board's amps."""


@dataclass(eq=False)
class HealthLog:
    """Health samples, one per camera frame (arrays of the same length).

    Attributes
    ----------
    time : ndarray
        Simulated seconds.
    effort : ndarray, (N, 2)
        Left and right motor torque as a share of the motor's limit, 0..1.
    motor_temperature : ndarray, (N, 2)
        °C.
    battery_voltage : ndarray
        Volts at the battery's terminals.
    tilt : ndarray
        Degrees from upright.
    """

    time: np.ndarray
    effort: np.ndarray
    motor_temperature: np.ndarray
    battery_voltage: np.ndarray
    tilt: np.ndarray


class HealthMonitor:
    """Samples the Q1's health from ``world`` once per frame (see the module docstring).

    Use :meth:`watch` to wrap the loop's detector, which ``follow`` calls once per frame, so
    sampling needs no change to the loop; or call :meth:`sample` yourself.
    """

    def __init__(self, world):
        self.world = world
        model = world.model
        self._motors = [model.actuator(f"{side}_wheel_motor").id for side in ("left", "right")]
        self._dofs = [model.joint(f"{side}_wheel_joint").dofadr[0] for side in ("left", "right")]
        self._limit = np.abs(model.actuator_forcerange[self._motors]).max(axis=1)
        self._body = model.body("q1").id
        self._rows = []
        self._temperature = np.full(2, MOTOR["ambient"])
        self._charge = 0.0  # amp-hours drawn
        self._last = None
        self._saturated_since = None

    def watch(self, detector):
        """``detector`` wrapped so that each call (each frame) first takes a health sample."""

        def watched(bgr):
            self.sample()
            return detector(bgr)

        return watched

    def sample(self):
        """Take one sample now (world time); returns the row as a dict."""
        data = self.world.data
        t = self.world.time
        dt = 0.0 if self._last is None else t - self._last
        self._last = t
        torque = np.abs(data.actuator_force[self._motors])
        current = torque / MOTOR["torque_constant"]
        heating = current**2 * MOTOR["resistance"]
        cooling = (self._temperature - MOTOR["ambient"]) / MOTOR["thermal_resistance"]
        self._temperature = self._temperature + dt * (heating - cooling) / MOTOR["heat_capacity"]
        speed = np.abs(data.qvel[self._dofs])
        # Battery current: the motors' electrical power (mechanical + copper loss) at the
        # pack's voltage, plus the board's draw.
        voltage = self._open_circuit()
        total = BATTERY["board_current"] + float(np.sum(torque * speed + heating)) / voltage
        self._charge += total * dt / 3600
        terminal = self._open_circuit() - total * BATTERY["resistance"]
        up = data.xmat[self._body].reshape(3, 3)[2, 2]
        tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(up)))))
        effort = torque / self._limit
        row = {
            "time": t,
            "effort": effort,
            "motor_temperature": self._temperature.copy(),
            "battery_voltage": terminal,
            "tilt": tilt,
        }
        self._rows.append(row)
        self._diagnose(row)
        return row

    def _open_circuit(self):
        used = min(1.0, self._charge / BATTERY["capacity_ah"])
        return BATTERY["full"] - (BATTERY["full"] - BATTERY["empty"]) * used

    def _diagnose(self, row):
        if row["effort"].max() < 0.99:
            self._saturated_since = None
        elif self._saturated_since is None:
            self._saturated_since = row["time"]
        elif row["time"] - self._saturated_since >= 1.0:
            _log.warning(
                "motor at full effort for 1 s at t = %.2f s: stalled or pushing something",
                row["time"],
            )
            self._saturated_since = math.inf  # once per stall
        if row["tilt"] > 20 and (len(self._rows) < 2 or self._rows[-2]["tilt"] <= 20):
            _log.warning(
                "tilt %.0f deg at t = %.2f s: the robot is tipping", row["tilt"], row["time"]
            )
        if row["battery_voltage"] < 7.0 and (
            len(self._rows) < 2 or self._rows[-2]["battery_voltage"] >= 7.0
        ):
            _log.warning("battery low: %.2f V", row["battery_voltage"])

    def log(self):
        """Every sample so far as a :class:`HealthLog`."""
        rows = self._rows
        return HealthLog(
            time=np.array([r["time"] for r in rows]),
            effort=np.array([r["effort"] for r in rows]).reshape(-1, 2),
            motor_temperature=np.array([r["motor_temperature"] for r in rows]).reshape(-1, 2),
            battery_voltage=np.array([r["battery_voltage"] for r in rows]),
            tilt=np.array([r["tilt"] for r in rows]),
        )
