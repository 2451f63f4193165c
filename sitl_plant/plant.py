"""The plant: airframe + wind + sensors on a fixed-step loop, controls held per control tick (pure, no I/O).

One :meth:`Plant.step` is one control tick: ``substeps = plant_rate_hz / control_rate_hz`` RK4 steps of
``dt = 1 / plant_rate_hz``, the wind updated once per RK4 step (at the step's start, then held), the
motor command held over the whole tick. Random streams: ``SeedSequence(config.sim.seed).spawn(2)``,
child 0 for the wind, child 1 for the sensors; :meth:`Plant.reset` replays them from the start.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from sitl_plant.airframe import Airframe, AirframeState, quaternion_to_euler
from sitl_plant.config import ConfigError, PlantConfig
from sitl_plant.sensors import Measurements, Sensors
from sitl_plant.wind import WindModel

_WIND_STREAM, _SENSOR_STREAM, _N_STREAMS = 0, 1, 2


Vec3 = tuple[float, float, float]


@dataclass(slots=True)
class Truth:
    """The plant's true state at ``t_s`` (NED world, FRD body, SI units).

    Fields are plain float tuples (it is made every tick: no per-tick arrays); ``np.asarray`` any of them,
    or build arrays for many ticks at once, as the in-process record and the logs do.
    """

    t_s: float
    position_ned_m: Vec3
    velocity_ned_mps: Vec3
    quaternion: tuple[float, float, float, float]  # w, x, y, z, body -> NED
    euler_rad: Vec3  # roll, pitch, yaw (ZYX)
    omega_body_rad_s: Vec3  # p, q, r (FRD)
    wind_ned_mps: Vec3  # total wind (mean + turbulence) held over the last tick
    drag_force_ned_n: Vec3  # eq 22 drag at this state and wind
    motor_speeds_rad_s: tuple[float, float, float, float]  # eq 13 numbering
    on_ground: bool
    mean_acceleration_ned_mps2: Vec3  # (v(t) - v(t - T_ctrl)) / T_ctrl over the tick just stepped
    acceleration_ned_mps2: Vec3  # instantaneous dv/dt at t_s with the motors and wind held (0 at rest)


class Plant:
    """Owns the :class:`Airframe`, the :class:`WindModel` and the :class:`Sensors` of one run."""

    def __init__(self, config: PlantConfig, seed: int | None = None):
        """``seed`` (>= 0) overrides ``config.sim.seed`` when given."""
        if seed is not None:
            config = replace(config, sim=replace(config.sim, seed=int(seed)))
        for name in ("airframe", "wind", "sensors", "sim"):
            try:
                getattr(config, name).validate()
            except ConfigError as exc:
                raise ConfigError(f"{name}.{exc}") from None
        self.config = config
        self.airframe = Airframe(config.airframe)
        self.substeps = config.sim.substeps
        self.dt_s = 1.0 / config.sim.plant_rate_hz
        self.control_period_s = self.substeps / config.sim.plant_rate_hz
        self.reset()

    def reset(self) -> None:
        """Back to the initial state at t = 0 (on the ground unless the initial z < 0), streams replayed."""
        sim = self.config.sim
        streams = [np.random.default_rng(s) for s in np.random.SeedSequence(sim.seed).spawn(_N_STREAMS)]
        # the wind is sampled once per control tick and held over its RK4 steps: the turbulence bandwidth
        # (V/L ~ 0.1-5 rad/s) is far below the 100 Hz control rate (docs/physics.md)
        self.wind = WindModel(self.config.wind, streams[_WIND_STREAM], self.control_period_s)
        self.sensors = Sensors(self.config.sensors, streams[_SENSOR_STREAM], self.config.airframe.gravity_mps2)
        self._state: AirframeState = self.airframe.initial_state(sim.initial_position_ned_m, sim.initial_euler_rad)
        self._steps = 0  # RK4 steps taken; t = steps / plant_rate_hz (no accumulated rounding)
        self._wind = tuple(float(w) for w in self.config.wind.mean_ned_mps)
        self._truth = self._make_truth((0.0, 0.0, 0.0))

    @property
    def state(self) -> AirframeState:
        """The airframe state (plain floats)."""
        return self._state

    @property
    def truth(self) -> Truth:
        """The truth at the current time."""
        return self._truth

    @property
    def t_s(self) -> float:
        return self._steps / self.config.sim.plant_rate_hz

    def measure(self) -> Measurements:
        """Sample every sensor at the current state."""
        s = self._state
        return self.sensors.sample_state(self.t_s, s.position_ned_m, s.velocity_ned_mps, s.quaternion, self._euler,
                                         s.omega_body_rad_s, self._acceleration)

    def step(self, motor_cmd_rad_s: Sequence[float]) -> Truth:
        """Advance one control tick with the four motor speed commands (rad/s, eq 13 numbering) held."""
        airframe, wind_model, dt, rate = self.airframe, self.wind, self.dt_s, self.config.sim.plant_rate_hz
        # one immutable tuple held for the tick: the airframe sanitises it once and caches its wrench
        cmd = tuple(motor_cmd_rad_s.tolist() if isinstance(motor_cmd_rad_s, np.ndarray) else motor_cmd_rad_s)
        state = self._state
        v0 = state.velocity_ned_mps
        wind = wind_model.update(self._steps / rate, state.position_ned_m, v0)
        state = airframe.advance(state, cmd, wind, dt, self.substeps)
        self._steps += self.substeps
        self._state, self._wind = state, wind
        v1 = state.velocity_ned_mps
        period = self.control_period_s
        self._truth = self._make_truth(((v1[0] - v0[0]) / period, (v1[1] - v0[1]) / period,
                                        (v1[2] - v0[2]) / period))
        return self._truth

    def _make_truth(self, mean_acceleration: tuple[float, float, float]) -> Truth:
        s, wind = self._state, self._wind
        self._euler = quaternion_to_euler(s.quaternion)
        self._acceleration = self.airframe.acceleration_ned(s, wind)
        return Truth(t_s=self.t_s, position_ned_m=s.position_ned_m, velocity_ned_mps=s.velocity_ned_mps,
                     quaternion=s.quaternion, euler_rad=self._euler, omega_body_rad_s=s.omega_body_rad_s,
                     wind_ned_mps=wind, drag_force_ned_n=self.airframe.drag_force_ned(s.velocity_ned_mps, wind),
                     motor_speeds_rad_s=s.motor_speeds_rad_s, on_ground=s.on_ground,
                     mean_acceleration_ned_mps2=mean_acceleration, acceleration_ned_mps2=self._acceleration)


__all__ = ["Plant", "Truth"]
