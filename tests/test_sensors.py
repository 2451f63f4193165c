"""Sensor models: noise statistics, physical readings (specific force, field, ISA, GPS), seeding."""

import math
from dataclasses import replace

import numpy as np
import pytest

from sitl_plant.airframe import euler_to_quaternion
from sitl_plant.config import SensorParams
from sitl_plant.plant import Truth
from sitl_plant.sensors import (EARTH_RADIUS_M, Sensors, geodetic_to_ned, isa_pressure_hpa, ned_to_geodetic,
                                pressure_altitude_m)

G = 9.81
N = 10_000


def make_truth(t=0.0, position=(1.0, -2.0, -3.0), euler=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0),
               omega=(0.0, 0.0, 0.0), acceleration=(0.0, 0.0, 0.0), on_ground=False):
    zeros = np.zeros(3)
    return Truth(t_s=t, position_ned_m=np.array(position, float), velocity_ned_mps=np.array(velocity, float),
                 quaternion=np.array(euler_to_quaternion(*euler)), euler_rad=np.array(euler, float),
                 omega_body_rad_s=np.array(omega, float), wind_ned_mps=zeros, drag_force_ned_n=zeros,
                 motor_speeds_rad_s=np.zeros(4), on_ground=on_ground, mean_acceleration_ned_mps2=zeros,
                 acceleration_ned_mps2=np.array(acceleration, float))


def sample_many(sensors, truth, n=N, rate_hz=100.0):
    out = []
    for k in range(n):
        truth.t_s = k / rate_hz
        out.append(sensors.sample(truth))
    return out


def check_stats(errors, mean, sd):
    """Sample mean within 5 standard errors, sample sd within 5 % (10k samples: its rel. s.e. is 0.7 %)."""
    errors = np.asarray(errors)
    n = errors.shape[0]
    assert np.all(np.abs(errors.mean(axis=0) - mean) < 5 * sd / math.sqrt(n) + 1e-15)
    assert np.all(np.abs(errors.std(axis=0, ddof=1) / sd - 1.0) < 0.05)


def test_position_and_attitude_noise_have_the_papers_mean_and_sd():
    p = SensorParams()
    truth = make_truth(euler=(0.1, -0.2, 0.3))
    ms = sample_many(Sensors(p, np.random.default_rng(0)), truth)
    check_stats([m.position_ned_m - truth.position_ned_m for m in ms], 0.005, 0.001)
    check_stats([m.euler_rad - truth.euler_rad for m in ms], 0.001, 0.001)
    assert (p.position_noise_mean_m, p.position_noise_std_m) == (0.005, 0.001)  # the paper's Figure 4
    assert (p.attitude_noise_mean_rad, p.attitude_noise_std_rad) == (0.001, 0.001)


def test_imu_mag_baro_noise_statistics():
    p = SensorParams()
    truth = make_truth(euler=(0.2, 0.1, -1.0), omega=(0.3, -0.2, 0.1))
    ms = sample_many(Sensors(p, np.random.default_rng(1)), truth)
    check_stats([m.gyro_rad_s - truth.omega_body_rad_s for m in ms], 0.0, p.gyro_noise_std_rad_s)
    accel = np.array([m.accel_mps2 for m in ms])
    check_stats(accel - accel.mean(axis=0), 0.0, p.accel_noise_std_mps2)
    mag = np.array([m.mag_gauss for m in ms])
    check_stats(mag - mag.mean(axis=0), 0.0, p.mag_noise_std_gauss)
    pressure = np.array([m.pressure_hpa for m in ms])
    check_stats(pressure - isa_pressure_hpa(p.home_alt_m - truth.position_ned_m[2]), 0.0, p.baro_noise_std_hpa)


def test_accelerometer_reads_specific_force_in_body_frame():
    sensors = Sensors(replace(SensorParams(), accel_noise_std_mps2=0.0), np.random.default_rng(2), G)
    # at rest (or hovering) level: -g on z
    assert sensors.sample(make_truth(on_ground=True)).accel_mps2 == pytest.approx((0.0, 0.0, -G), abs=1e-12)
    # hovering rolled right by 0.3 rad: gravity reaction (0, 0, -g) NED seen in FRD
    roll = 0.3
    m = sensors.sample(make_truth(euler=(roll, 0.0, 0.0)))
    assert m.accel_mps2 == pytest.approx((0.0, -G * math.sin(roll), -G * math.cos(roll)), abs=1e-12)
    # free fall reads zero; accelerating north at 2 m/s^2 level reads +2 on x
    assert sensors.sample(make_truth(acceleration=(0.0, 0.0, G))).accel_mps2 == pytest.approx((0, 0, 0), abs=1e-12)
    m = sensors.sample(make_truth(acceleration=(2.0, 0.0, 0.0)))
    assert m.accel_mps2 == pytest.approx((2.0, 0.0, -G), abs=1e-12)


def test_accelerometer_mean_reads_minus_g_at_rest_with_noise():
    sensors = Sensors(SensorParams(), np.random.default_rng(3), G)
    accel = np.array([m.accel_mps2 for m in sample_many(sensors, make_truth(on_ground=True), 2000)])
    assert accel.mean(axis=0) == pytest.approx((0.0, 0.0, -G), abs=5 * 0.05 / math.sqrt(2000))


def test_magnetometer_rotates_the_earth_field_into_the_body():
    p = replace(SensorParams(), mag_noise_std_gauss=0.0)
    sensors = Sensors(p, np.random.default_rng(4))
    mn, me, md = p.mag_field_ned_gauss
    assert sensors.sample(make_truth()).mag_gauss == pytest.approx((mn, me, md), abs=1e-12)
    # facing east (yaw +90 deg): body x = east, body y = south
    assert sensors.sample(make_truth(euler=(0.0, 0.0, math.pi / 2))).mag_gauss == pytest.approx((me, -mn, md),
                                                                                              abs=1e-12)


def test_barometer_altitude_tracks_minus_z():
    p = SensorParams()
    # ISA table: 954.61 hPa at 500 m, dp/dh = -0.1137 hPa/m there, so 955.98 hPa at 488 m
    assert isa_pressure_hpa(p.home_alt_m) == pytest.approx(955.98, abs=0.01)
    assert isa_pressure_hpa(500.0) == pytest.approx(954.61, abs=0.01)
    assert pressure_altitude_m(isa_pressure_hpa(1234.5)) == pytest.approx(1234.5, abs=1e-9)
    sensors = Sensors(p, np.random.default_rng(5))
    for z in (0.0, -2.0, -10.0, -100.0):
        ms = sample_many(sensors, make_truth(position=(0.0, 0.0, z)), 400)
        altitude = np.mean([m.pressure_altitude_m for m in ms]) - p.home_alt_m
        assert altitude == pytest.approx(-z, abs=0.03)  # 0.01 hPa ~ 8.5 cm per sample, /sqrt(400)
        assert ms[0].temperature_c == pytest.approx(p.temperature_c + 0.0065 * z)


def test_gps_fixes_at_its_rate_around_home():
    p = SensorParams()
    sensors = Sensors(p, np.random.default_rng(6))
    truth = make_truth(position=(1000.0, -500.0, -20.0), velocity=(1.0, 2.0, -0.5))
    ms = sample_many(sensors, truth, 2000)  # 20 s at 100 Hz
    new = [m for m in ms if m.gps_new_fix]
    assert len(new) == 200 and ms[0].gps_new_fix
    assert [k for k, m in enumerate(ms) if m.gps_new_fix][:3] == [0, 10, 20]
    assert ms[5].gps_lat_deg == ms[0].gps_lat_deg and list(ms[5].gps_velocity_ned_mps) == \
        list(ms[0].gps_velocity_ned_mps)
    ned = np.array([geodetic_to_ned(m.gps_lat_deg, m.gps_lon_deg, m.gps_alt_m, p.home_lat_deg, p.home_lon_deg,
                                    p.home_alt_m) for m in new])
    check_stats_loose = 5 * p.gps_noise_std_m / math.sqrt(len(new))
    assert ned.mean(axis=0) == pytest.approx((1000.0, -500.0, -20.0), abs=check_stats_loose)
    assert np.all(np.abs(ned.std(axis=0, ddof=1) / p.gps_noise_std_m - 1.0) < 0.2)
    vel = np.array([m.gps_velocity_ned_mps for m in new])
    assert vel.mean(axis=0) == pytest.approx((1.0, 2.0, -0.5), abs=5 * p.gps_velocity_noise_std_mps / math.sqrt(200))
    # flat-earth conversion: 1 km north is 1000 / R rad of latitude
    lat, lon, alt = ned_to_geodetic(1000.0, 0.0, -20.0, p.home_lat_deg, p.home_lon_deg, p.home_alt_m)
    assert lat - p.home_lat_deg == pytest.approx(math.degrees(1000.0 / EARTH_RADIUS_M), rel=1e-12)
    assert (lon, alt) == (p.home_lon_deg, p.home_alt_m + 20.0)


def test_yaw_measurement_is_wrapped():
    sensors = Sensors(replace(SensorParams(), attitude_noise_mean_rad=0.01), np.random.default_rng(7))
    yaws = [m.euler_rad[2] for m in sample_many(sensors, make_truth(euler=(0.0, 0.0, math.pi - 1e-3)), 200)]
    assert all(-math.pi < y <= math.pi for y in yaws) and min(yaws) < -3.0


def test_same_seed_same_stream_different_seed_different_stream():
    def stream(seed):
        ms = sample_many(Sensors(SensorParams(), np.random.default_rng(seed)), make_truth(), 300)
        return np.array([np.concatenate([m.position_ned_m, m.euler_rad, m.gyro_rad_s, m.accel_mps2, m.mag_gauss,
                                         [m.pressure_hpa, m.gps_lat_deg, m.gps_lon_deg, m.gps_alt_m],
                                         m.gps_velocity_ned_mps]) for m in ms])

    assert np.array_equal(stream(11), stream(11))
    assert not np.any(stream(11)[:, :3] == stream(12)[:, :3])


def test_noise_scale_multiplies_every_noise_signal_and_zero_gives_the_truth():
    truth = make_truth(euler=(0.1, -0.2, 0.3), omega=(0.3, -0.2, 0.1))
    base = sample_many(Sensors(SensorParams(), np.random.default_rng(9)), truth, 500)
    doubled = sample_many(Sensors(SensorParams(noise_scale=2.0), np.random.default_rng(9)), truth, 500)
    exact = sample_many(Sensors(SensorParams(noise_scale=0.0), np.random.default_rng(9)), truth, 5)
    for field in ("position_ned_m", "euler_rad", "gyro_rad_s"):
        true = {"position_ned_m": truth.position_ned_m, "euler_rad": truth.euler_rad,
                "gyro_rad_s": truth.omega_body_rad_s}[field]
        e1 = np.array([getattr(m, field) for m in base]) - true
        e2 = np.array([getattr(m, field) for m in doubled]) - true
        np.testing.assert_allclose(e2, 2.0 * e1, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose([getattr(m, field) for m in exact], [true] * 5, rtol=0, atol=1e-15)
    with pytest.raises(Exception, match="noise_scale"):
        Sensors(SensorParams(noise_scale=-1.0), np.random.default_rng(0))
