"""Sensor specifications: ``models/<vehicle>/sensors.toml`` checked into frozen dataclasses.

Units are SI at this edge too, with the datasheet's customary units converted in
the file's comments. White noise is given as a density (per sqrt(Hz)) for the
IMU, whose output a filter integrates, and as a standard deviation per sample for
the aiding sensors. A bias is drawn once per run from N(0, bias_sigma^2) (the
turn-on bias) and then walks with ``bias_random_walk`` (per sqrt(s)). ``position`` is a
sensor's mounting position in the body frame (m, FRD, from the body origin; default the origin);
the IMU's is its MJCF site's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

from ..catalog import vehicle_dir
from ..config import NonNegative, Positive, Vec, load_typed, read_toml
from ..errors import ConfigError

PositiveFloat = Annotated[float, Positive()]
NonNegativeFloat = Annotated[float, NonNegative()]
Vec3 = Annotated[tuple, Vec(3)]


@dataclass(frozen=True)
class ImuSpec:
    """Accelerometer and gyro triad at an MJCF site (its ``accelerometer``/``gyro`` sensors).

    accel_noise_density: velocity random walk (m/s^2/sqrt(Hz)); accel_bias_sigma (m/s^2);
    accel_bias_random_walk (m/s^2/sqrt(s)); accel_range (m/s^2, per axis);
    gyro_noise_density: angle random walk (rad/s/sqrt(Hz)); gyro_bias_sigma (rad/s);
    gyro_bias_random_walk (rad/s/sqrt(s)); gyro_range (rad/s, per axis).
    """

    site: str
    rate: PositiveFloat
    latency: NonNegativeFloat
    accel_noise_density: NonNegativeFloat
    accel_bias_sigma: NonNegativeFloat
    accel_bias_random_walk: NonNegativeFloat
    accel_range: PositiveFloat
    gyro_noise_density: NonNegativeFloat
    gyro_bias_sigma: NonNegativeFloat
    gyro_bias_random_walk: NonNegativeFloat
    gyro_range: PositiveFloat


@dataclass(frozen=True)
class ScalarSpec:
    """A sensor of one quantity: rate (Hz), latency (s), white noise std per sample,
    turn-on bias std, bias random walk (per sqrt(s)), and the range [min, max] it reads."""

    rate: PositiveFloat
    latency: NonNegativeFloat
    noise_sigma: NonNegativeFloat
    bias_sigma: NonNegativeFloat
    bias_random_walk: NonNegativeFloat
    range_min: float
    range_max: float

    def __post_init__(self):
        if not self.range_min < self.range_max:
            raise ConfigError(f"need range_min < range_max, found {self.range_min} and {self.range_max}",
                              field="range_max")


@dataclass(frozen=True)
class PressureSpec(ScalarSpec):
    """A pressure (depth) sensor: a :class:`ScalarSpec` mounted at ``position`` (m, body FRD)."""

    position: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class DvlSpec:
    """Doppler velocity log: bottom lock between altitude_min and altitude_max (m) over the
    scene's seabed; otherwise ``no_bottom``: "water_track" (velocity relative to the water)
    or "drop" (no reading). dual_mode: with bottom lock each ping also gives a water-track
    velocity (as dual-mode DVLs do). noise_sigma (m/s per axis and ping, both modes),
    max_speed (m/s per axis)."""

    rate: PositiveFloat
    latency: NonNegativeFloat
    noise_sigma: NonNegativeFloat
    bias_sigma: NonNegativeFloat
    bias_random_walk: NonNegativeFloat
    altitude_min: NonNegativeFloat
    altitude_max: PositiveFloat
    max_speed: PositiveFloat
    no_bottom: Literal["water_track", "drop"] = "water_track"
    dual_mode: bool = True
    position: Vec3 = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not self.altitude_min < self.altitude_max:
            raise ConfigError(f"need altitude_min < altitude_max, found {self.altitude_min} and "
                              f"{self.altitude_max}", field="altitude_max")


@dataclass(frozen=True)
class UsblSpec:
    """Acoustic position fixes of the vehicle's transponder (at ``position``, body FRD) from a
    transceiver at ``transceiver_position`` (m, NED):
    noise std per axis max(noise_floor, noise_fraction x slant range) (m), latency =
    processing latency (s) + two-way travel time at sound_speed (m/s), fixes out to max_range (m)."""

    rate: PositiveFloat
    latency: NonNegativeFloat
    noise_floor: NonNegativeFloat
    noise_fraction: NonNegativeFloat
    max_range: PositiveFloat
    sound_speed: PositiveFloat = 1500.0
    transceiver_position: Vec3 = (0.0, 0.0, 0.0)
    position: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class GpsSpec:
    """Horizontal fixes (noise std per axis, m) only while the antenna is out of the water:
    the antenna (at ``position``) shallower than max_depth (m)."""

    rate: PositiveFloat
    latency: NonNegativeFloat
    noise_sigma: NonNegativeFloat
    max_depth: float
    position: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SensorSuiteSpec:
    """Every sensor of a vehicle (``sensors.toml``)."""

    imu: ImuSpec
    compass: ScalarSpec
    pressure: PressureSpec
    dvl: DvlSpec
    usbl: UsblSpec
    gps: GpsSpec


def sensors_file(vehicle: str) -> Path:
    """``sensors.toml`` in the vehicle's folder."""
    return vehicle_dir(vehicle) / "sensors.toml"


def load_sensor_specs(vehicle: str) -> SensorSuiteSpec:
    """The vehicle's sensor suite; ConfigError naming the file and field when it is missing or bad."""
    path = sensors_file(vehicle)
    if not path.is_file():
        raise ConfigError(f"vehicle '{vehicle}' declares no sensors (no sensors.toml beside its MJCF)",
                          file=str(path))
    return load_typed(SensorSuiteSpec, read_toml(path), file=str(path))
