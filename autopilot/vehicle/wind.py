"""The vehicle's one wind estimate: eq 22 inverted on the drag part of the observers' disturbance (pure).

WIND_COV, the Zenoh ``wind`` topic and the logs all read :class:`WindEstimator`; it is valid only while the
vehicle flies closed loop in the air (on the ground the disturbance estimate holds the ground's reaction, not
drag) and is None otherwise.

With the thrust vector F (NED) the true translational dynamics are ä = g e3 + F/m + D/m, the observers' nominal
model ä = b̂u + z3 with b̂u = g e3 + F/m_u (eqs 19–21 with the nominal mass m_u), so z3 = (1/m − 1/m_u) F + D/m.
Since F/m_u = b̂u − g e3 (``diagnostics.nominal_input``), the drag acceleration is

    D/m = z3 + (1 − m_u/m)(b̂u − g e3),

with the true mass m taken from the hover thrust the vehicle learns (m ≈ T_hover/g): this removes the
nominal-mass error (m = 2 kg flown with m_u = 1.75 kg reads as a 6 m/s downdraft otherwise); a steady vertical
wind cannot be told from a mass error in hover and is trimmed out with it. The drag acceleration and the
velocity are low-passed (τ = :data:`TAU_S`), then eq 22, D = −½ρBA(ḋ − v_w)|ḋ − v_w| per axis, gives

    v_w = ḋ + sign(D)·√(2|D|/(ρBA)).

The variability (WIND_COV var_horiz / var_vert, 1-STD in m/s as the spec says) is the deviation of the
estimate about its 10 s mean. The filter steps every :data:`UPDATE_PERIOD_S` on the mean of the ticks in
between (a boxcar before the low-pass, far below its corner): the other ticks cost a few additions.
"""

from __future__ import annotations

import math

from autopilot.config import VehicleModel
from autopilot.control.types import ControllerDiagnostics, Vec3

#: Time constant (s) of the low-pass on the drag acceleration before the eq 22 inversion. The inversion's square
#: root magnifies noise about zero drag (a calm axis), so the estimate is smoothed over a few seconds.
TAU_S = 2.0
#: Time constant (s) of the slow mean the variability (1-STD) is measured against.
VARIABILITY_TAU_S = 10.0
#: The filter's step (s): the ticks in between are averaged.
UPDATE_PERIOD_S = 0.1


def drag_acceleration_ned(diagnostics: ControllerDiagnostics, nominal_mass_kg: float, hover_mass_kg: float,
                          gravity_mps2: float) -> tuple[float, float, float]:
    """D/m (m/s², NED) from the translational z3 and b̂u of one controller step (module docstring)."""
    k = 1.0 - nominal_mass_kg / hover_mass_kg
    zx, zy, zz = diagnostics.z3[:3]
    bx, by, bz = diagnostics.nominal_input[:3]
    return zx + k * bx, zy + k * by, zz + k * (bz - gravity_mps2)


def invert_drag(drag_acc_mps2: Vec3, velocity_ned_mps: Vec3, mass_kg: float, drag_coeff: Vec3,
                drag_area_m2: Vec3, air_density_kgm3: float) -> tuple[float, float, float]:
    """Wind (m/s NED) from the drag acceleration by eq 22 per axis: v_w = ḋ + sign(D)·√(2|D|/(ρBA))."""
    out = []
    for acc, v, b, a in zip(drag_acc_mps2, velocity_ned_mps, drag_coeff, drag_area_m2):
        drag_n = mass_kg * acc
        out.append(v + math.copysign(math.sqrt(abs(drag_n) / (0.5 * air_density_kgm3 * b * a)), drag_n))
    return out[0], out[1], out[2]


class WindEstimator:
    """``update(dt_s, diagnostics, velocity, hover_thrust_n)`` each tick while flying closed loop in the air;
    ``reset()`` otherwise. :attr:`wind_ned_mps` is None until an estimate exists."""

    def __init__(self, model: VehicleModel):
        self.model = model
        self.reset()

    def reset(self) -> None:
        self._acc: list[float] | None = None
        self._vel = [0.0, 0.0, 0.0]
        self.wind_ned_mps: tuple[float, float, float] | None = None
        self._mean: list[float] | None = None
        self._var = [0.0, 0.0, 0.0]
        self._window = [0.0] * 7  # Σ dt, Σ z3·dt (3), Σ velocity·dt (3) since the last filter step

    def update(self, dt_s: float, diagnostics: ControllerDiagnostics, velocity_ned_mps: Vec3,
               hover_thrust_n: float) -> None:
        w = self._window
        zx, zy, zz = diagnostics.z3[:3]
        vx, vy, vz = velocity_ned_mps
        if not (dt_s > 0.0 and math.isfinite(zx + zy + zz + vx + vy + vz)):
            return
        w[0] += dt_s
        w[1] += zx * dt_s
        w[2] += zy * dt_s
        w[3] += zz * dt_s
        w[4] += vx * dt_s
        w[5] += vy * dt_s
        w[6] += vz * dt_s
        if w[0] < UPDATE_PERIOD_S - 1e-9:
            return
        m = self.model
        hover_mass = hover_thrust_n / m.gravity_mps2
        span = w[0]
        self._window = [0.0] * 7
        if hover_mass > 0.0:  # D/m from the window's mean z3 and this tick's b̂u (the thrust changes slowly)
            mean = ControllerDiagnostics(z3=(w[1] / span, w[2] / span, w[3] / span),
                                         nominal_input=diagnostics.nominal_input)
            self._step(span, drag_acceleration_ned(mean, m.mass_kg, hover_mass, m.gravity_mps2),
                       (w[4] / span, w[5] / span, w[6] / span), hover_mass)

    def _step(self, dt_s: float, acc: Vec3, vel: Vec3, hover_mass: float) -> None:
        m = self.model
        if self._acc is None:
            self._acc, self._vel = list(acc), list(vel)
        else:
            k = min(1.0, dt_s / TAU_S)
            for i in range(3):
                self._acc[i] += k * (acc[i] - self._acc[i])
                self._vel[i] += k * (vel[i] - self._vel[i])
        w = invert_drag(self._acc, self._vel, hover_mass, m.drag_coeff, m.drag_area_m2, m.air_density_kgm3)
        self.wind_ned_mps = w
        if self._mean is None:
            self._mean = list(w)
        else:
            k = min(1.0, dt_s / VARIABILITY_TAU_S)
            for i in range(3):
                self._mean[i] += k * (w[i] - self._mean[i])
                self._var[i] += k * ((w[i] - self._mean[i]) ** 2 - self._var[i])

    @property
    def pending(self) -> bool:
        """Samples are waiting for the next filter step."""
        return self._window[0] > 0.0

    @property
    def std_horizontal_mps(self) -> float:
        return math.sqrt(self._var[0] + self._var[1])

    @property
    def std_vertical_mps(self) -> float:
        return math.sqrt(self._var[2])


__all__ = ["WindEstimator", "drag_acceleration_ned", "invert_drag", "TAU_S", "VARIABILITY_TAU_S"]
