"""Zenoh telemetry payloads: builders from typed inputs, their JSON Schemas (versioned) and ``validate``.

Every payload is a JSON object with ``"schema": "fxt-sitl/<topic>/<version>"`` and ``"t"`` (simulation time
of the sample, s), published on ``sitl/<vehicle>/<topic>`` (docs/zenoh.md). Vectors are lists of floats in
the frames of docs/architecture.md (NED world, FRD body); per-channel arrays follow
:data:`autopilot.control.types.CHANNELS`. Builders copy their inputs into plain Python values, so a payload
may be handed to another thread while the caller keeps mutating its arrays.

``python -m autopilot.telemetry.schema`` prints every JSON Schema.
"""

from __future__ import annotations

import math
import re
from typing import Any, Mapping

import numpy as np

from autopilot.control.types import CHANNELS, Command, ControllerDiagnostics, Measurement, Reference

SCHEMA_VERSION = 1
TOPICS = ("state", "attitude", "position", "estimator", "controller", "wind", "timing", "status")
MAVLINK_PREFIX = "mavlink/"


class SchemaError(ValueError):
    """A payload does not match its schema; the message names the field."""


def schema_id(topic: str) -> str:
    """``fxt-sitl/<topic>/<version>``; every ``mavlink/<MSG>`` topic shares ``fxt-sitl/mavlink/1``."""
    base = "mavlink" if topic.startswith(MAVLINK_PREFIX) else topic
    return f"fxt-sitl/{base}/{SCHEMA_VERSION}"


# ---------------------------------------------------------------------------------------------- helpers

def _vec(x, n: int | None = None) -> list[float]:
    out = np.asarray(x, dtype=float).ravel().tolist()
    if n is not None and len(out) != n:
        raise ValueError(f"expected {n} values, got {len(out)}")
    return out


def _opt_vec(x, n: int) -> list[float] | None:
    return None if x is None else _vec(x, n)


def _head(topic: str, t: float) -> dict[str, Any]:
    return {"schema": schema_id(topic), "t": float(t)}


def quaternion_wxyz(euler_rad) -> list[float]:
    """Body→NED quaternion (w, x, y, z) of ZYX Euler angles (roll, pitch, yaw)."""
    r, p, y = (0.5 * float(a) for a in euler_rad)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def _distribution(d: Mapping[str, Any] | None) -> dict[str, float | None] | None:
    """A latency distribution (``autopilot.timing.distribution``) with NaN → None."""
    if d is None:
        return None
    out = {}
    for key, value in d.items():
        v = float(value)
        out[str(key)] = v if math.isfinite(v) else None
    return out


# ---------------------------------------------------------------------------------------------- builders

def state(t: float, diagnostics: ControllerDiagnostics) -> dict:
    """Observer state estimate: z1 (position, attitude) and z2 (their rates) of the six channels."""
    z1, z2 = _vec(diagnostics.z1, 6), _vec(diagnostics.z2, 6)
    return {**_head("state", t), "position_ned_m": z1[:3], "velocity_ned_mps": z2[:3],
            "euler_rad": z1[3:], "euler_rate_rad_s": z2[3:]}


def attitude(t: float, measurement: Measurement, diagnostics: ControllerDiagnostics | None = None,
             reference: Reference | None = None) -> dict:
    """Measured attitude (roll, pitch, yaw and quaternion), gyro, and the desired attitude if known."""
    desired = None
    if diagnostics is not None:
        desired = [float(diagnostics.desired_roll_rad), float(diagnostics.desired_pitch_rad),
                   float(reference.yaw_rad) if reference is not None else None]
    return {**_head("attitude", t),
            "euler_rad": _vec(measurement.euler_rad, 3),
            "quaternion_wxyz": quaternion_wxyz(measurement.euler_rad),
            "gyro_rad_s": _opt_vec(measurement.gyro_rad_s, 3),
            "desired_euler_rad": desired}


def position(t: float, measurement: Measurement, reference: Reference | None = None) -> dict:
    """Measured NED position, altitude h = −z, and the reference and tracking error if flying one."""
    p = _vec(measurement.position_ned_m, 3)
    ref = None if reference is None else _vec(reference.position_ned_m, 3)
    return {**_head("position", t), "position_ned_m": p, "altitude_m": -p[2], "reference_ned_m": ref,
            "error_ned_m": None if ref is None else [a - b for a, b in zip(p, ref)]}


def estimator(t: float, diagnostics: ControllerDiagnostics, observer: str | None = None) -> dict:
    """Per-channel observer estimates (eq 39 for the FxtESO): output z1, rate z2, total disturbance z3."""
    return {**_head("estimator", t), "observer": observer, "channels": list(CHANNELS),
            "output_estimate": _vec(diagnostics.z1, 6), "rate_estimate": _vec(diagnostics.z2, 6),
            "disturbance_estimate": _vec(diagnostics.z3, 6),
            "nominal_input": _vec(diagnostics.nominal_input, 6)}


def controller(t: float, command: Command, name: str | None = None) -> dict:
    """Sliding variables (43, 50), adaptive gains (47 / 84), thrust, torques and motor speeds."""
    d = command.diagnostics
    return {**_head("controller", t), "controller": name, "channels": list(CHANNELS),
            "sigma": _vec(d.sigma, 6), "adaptive_gain": _vec(d.gain_k1, 6),
            "thrust_n": float(command.thrust_n), "torque_nm": _vec(command.torque_nm, 3),
            "motor_speeds_rad_s": _vec(command.motor_speeds_rad_s, 4),
            "desired_roll_rad": float(d.desired_roll_rad), "desired_pitch_rad": float(d.desired_pitch_rad)}


def wind(t: float, wind_ned_mps, disturbance_ned_mps2=None) -> dict:
    """The vehicle's wind estimate (:class:`autopilot.vehicle.wind.WindEstimator`: eq 22 inverted on the drag part
    of the observers' disturbance, the same estimate WIND_COV carries) and the translational disturbance z3 it
    came from. ``direction_from_deg``: where the horizontal wind blows from, clockwise from north
    (meteorological). Published only while the estimate exists (flying closed loop in the air)."""
    w = _vec(wind_ned_mps, 3)
    return {**_head("wind", t), "wind_ned_mps": w, "speed_mps": math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2),
            "horizontal_speed_mps": math.hypot(w[0], w[1]),
            "direction_from_deg": math.degrees(math.atan2(-w[1], -w[0])) % 360.0,
            "disturbance_ned_mps2": None if disturbance_ned_mps2 is None else _vec(disturbance_ned_mps2)[:3],
            "method": "vehicle-wind-estimate"}


def timing(t: float, summary: Mapping[str, Any], *, rate_hz: float | None = None,
           deadline_misses: int | None = None, telemetry: Mapping[str, int] | None = None) -> dict:
    """Loop statistics: ``summary`` is :meth:`autopilot.timing.TickTimer.summary` (ticks and ``*_ms``
    distributions); ``telemetry`` the bridge's counters (:meth:`ZenohBridge.stats`)."""
    out = {**_head("timing", t), "ticks": int(summary["ticks"]),
           "rate_hz": None if rate_hz is None else float(rate_hz),
           "deadline_misses": None if deadline_misses is None else int(deadline_misses),
           "telemetry": None if telemetry is None else {str(k): int(v) for k, v in telemetry.items()}}
    for key, value in summary.items():
        if key.endswith("_ms"):
            out[key] = _distribution(value)
    return out


def status(t: float, *, mode: str, armed: bool, landed_state: str | None = None, controller: str | None = None,
           mission_current: int | None = None, mission_count: int | None = None,
           failsafe: str | None = None) -> dict:
    """Mode, armed, landed state, mission progress; call as ``status(t, **status_dict)``."""
    return {**_head("status", t), "mode": str(mode), "armed": bool(armed),
            "landed_state": None if landed_state is None else str(landed_state),
            "controller": None if controller is None else str(controller),
            "mission_current": None if mission_current is None else int(mission_current),
            "mission_count": None if mission_count is None else int(mission_count),
            "failsafe": None if failsafe is None else str(failsafe)}


def mavlink(t: float, message) -> dict:
    """A MAVLink message (pymavlink message or its ``to_dict()``) for ``mavlink/<MSG>``."""
    fields = dict(message.to_dict() if hasattr(message, "to_dict") else message)
    name = str(fields.pop("mavpackettype", "UNKNOWN"))
    return {**_head(MAVLINK_PREFIX + name, t), "msg": name, "fields": fields}


def mavlink_topic(message) -> str:
    """``mavlink/<MSG>`` for a pymavlink message."""
    return MAVLINK_PREFIX + message.get_type()


# ---------------------------------------------------------------------------------------------- schemas

_NUM = {"type": "number"}
_NULL_NUM = {"type": ["number", "null"]}
_INT = {"type": "integer", "minimum": 0}
_NULL_INT = {"type": ["integer", "null"], "minimum": 0}
_NULL_STR = {"type": ["string", "null"]}


def _arr(n: int, item=None, nullable: bool = False) -> dict:
    return {"type": ["array", "null"] if nullable else "array", "items": item or _NUM, "minItems": n, "maxItems": n}


def _dist(nullable: bool = True) -> dict:
    return {"type": ["object", "null"] if nullable else "object",
            "additionalProperties": {"type": ["number", "null"]}, "required": ["p50", "p99", "max"]}


def _topic_schema(topic: str, props: dict[str, Any], *, closed: bool = True) -> dict:
    base = {"schema": {"const": schema_id(topic)}, "t": _NUM}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": schema_id(topic),
            "title": f"sitl/<vehicle>/{topic}", "type": "object", "required": list(base) + list(props),
            "properties": {**base, **props}, "additionalProperties": not closed}


_CHANNEL_ARRAY = _arr(6)
SCHEMAS: dict[str, dict] = {
    "state": _topic_schema("state", {"position_ned_m": _arr(3), "velocity_ned_mps": _arr(3),
                                     "euler_rad": _arr(3), "euler_rate_rad_s": _arr(3)}),
    "attitude": _topic_schema("attitude", {"euler_rad": _arr(3), "quaternion_wxyz": _arr(4),
                                           "gyro_rad_s": _arr(3, nullable=True),
                                           "desired_euler_rad": _arr(3, _NULL_NUM, nullable=True)}),
    "position": _topic_schema("position", {"position_ned_m": _arr(3), "altitude_m": _NUM,
                                           "reference_ned_m": _arr(3, nullable=True),
                                           "error_ned_m": _arr(3, nullable=True)}),
    "estimator": _topic_schema("estimator", {"observer": _NULL_STR, "channels": {"const": list(CHANNELS)},
                                             "output_estimate": _CHANNEL_ARRAY, "rate_estimate": _CHANNEL_ARRAY,
                                             "disturbance_estimate": _CHANNEL_ARRAY,
                                             "nominal_input": _CHANNEL_ARRAY}),
    "controller": _topic_schema("controller", {"controller": _NULL_STR, "channels": {"const": list(CHANNELS)},
                                               "sigma": _CHANNEL_ARRAY, "adaptive_gain": _CHANNEL_ARRAY,
                                               "thrust_n": {"type": "number", "minimum": 0},
                                               "torque_nm": _arr(3), "motor_speeds_rad_s": _arr(4),
                                               "desired_roll_rad": _NUM, "desired_pitch_rad": _NUM}),
    "wind": _topic_schema("wind", {"wind_ned_mps": _arr(3), "speed_mps": {"type": "number", "minimum": 0},
                                   "horizontal_speed_mps": {"type": "number", "minimum": 0},
                                   "direction_from_deg": {"type": "number", "minimum": 0},
                                   "disturbance_ned_mps2": _arr(3, nullable=True), "method": {"type": "string"}}),
    "timing": {**_topic_schema("timing", {"ticks": _INT, "rate_hz": _NULL_NUM, "deadline_misses": _NULL_INT,
                                          "telemetry": {"type": ["object", "null"],
                                                        "additionalProperties": _INT}},
                               closed=False),
               "patternProperties": {"_ms$": _dist()}},
    "status": _topic_schema("status", {"mode": {"type": "string"}, "armed": {"type": "boolean"},
                                       "landed_state": _NULL_STR, "controller": _NULL_STR,
                                       "mission_current": _NULL_INT, "mission_count": _NULL_INT,
                                       "failsafe": _NULL_STR}),
    "mavlink": _topic_schema("mavlink/<MSG>", {"msg": {"type": "string", "pattern": "^[A-Z0-9_]+$"},
                                               "fields": {"type": "object"}}),
    "snapshot": _topic_schema("snapshot", {"vehicle": {"type": "string"}, "topics": {"type": "object"},
                                           "bridge": {"type": "object", "additionalProperties": _INT}},
                              closed=False),
    "params": _topic_schema("params", {"vehicle": {"type": "string"}, "params": {"type": "object"}}),
}
SCHEMAS["mavlink"]["properties"]["schema"] = {"const": schema_id("mavlink/X")}
SCHEMAS["mavlink"]["$id"] = schema_id("mavlink/X")
_BY_ID = {s["$id"]: s for s in SCHEMAS.values()}

_JSON_TYPES = {
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "string": lambda v: isinstance(v, str), "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None, "array": lambda v: isinstance(v, list), "object": lambda v: isinstance(v, dict),
}


def _check(value: Any, schema: Mapping[str, Any], path: str) -> None:
    """The JSON Schema subset the schemas above use."""
    if "const" in schema and value != schema["const"]:
        raise SchemaError(f"{path}: must be {schema['const']!r} (got {value!r})")
    if "type" in schema:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(_JSON_TYPES[tp](value) for tp in types):
            raise SchemaError(f"{path}: expected {' or '.join(types)} (got {value!r})")
    if value is None:
        return
    if "minimum" in schema and isinstance(value, (int, float)) and value < schema["minimum"]:
        raise SchemaError(f"{path}: must be >= {schema['minimum']} (got {value!r})")
    if "pattern" in schema and isinstance(value, str) and not re.search(schema["pattern"], value):
        raise SchemaError(f"{path}: must match {schema['pattern']} (got {value!r})")
    if isinstance(value, list):
        if not schema.get("minItems", 0) <= len(value) <= schema.get("maxItems", len(value)):
            raise SchemaError(f"{path}: expected {schema.get('minItems')} items (got {len(value)})")
        for i, item in enumerate(value):
            if "items" in schema:
                _check(item, schema["items"], f"{path}[{i}]")
    if isinstance(value, dict):
        for key in schema.get("required", ()):
            if key not in value:
                raise SchemaError(f"{path}.{key}: missing" if path else f"{key}: missing")
        props = schema.get("properties", {})
        patterns = schema.get("patternProperties", {})
        extra = schema.get("additionalProperties", True)
        for key, item in value.items():
            sub = f"{path}.{key}" if path else key
            if key in props:
                _check(item, props[key], sub)
                continue
            matched = [s for pat, s in patterns.items() if re.search(pat, key)]
            for s in matched:
                _check(item, s, sub)
            if matched:
                continue
            if extra is False:
                raise SchemaError(f"{sub}: unknown field")
            if isinstance(extra, dict):
                _check(item, extra, sub)


def validate(payload: Any, topic: str | None = None) -> None:
    """Raise :class:`SchemaError` unless ``payload`` (decoded JSON) matches its schema (and ``topic``)."""
    if not isinstance(payload, dict):
        raise SchemaError(f"payload: expected an object (got {type(payload).__name__})")
    sid = payload.get("schema")
    if topic is not None and sid != schema_id(topic):
        raise SchemaError(f"schema: expected {schema_id(topic)!r} for topic {topic!r} (got {sid!r})")
    if sid not in _BY_ID:
        raise SchemaError(f"schema: unknown schema id {sid!r}")
    _check(payload, _BY_ID[sid], "")
    if topic is not None and topic.startswith(MAVLINK_PREFIX) and payload["msg"] != topic[len(MAVLINK_PREFIX):]:
        raise SchemaError(f"msg: expected {topic[len(MAVLINK_PREFIX):]!r} (got {payload['msg']!r})")


__all__ = ["SCHEMA_VERSION", "TOPICS", "MAVLINK_PREFIX", "SCHEMAS", "SchemaError", "schema_id", "validate",
           "state", "attitude", "position", "estimator", "controller", "wind", "timing", "status", "mavlink",
           "mavlink_topic", "quaternion_wxyz"]


if __name__ == "__main__":
    import json

    print(json.dumps(SCHEMAS, indent=2))
