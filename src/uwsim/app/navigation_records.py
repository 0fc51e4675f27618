"""Navigation in the run records: each sensor on its own MCAP topic and in Rerun beside the truth.

MCAP: ``/navigation/estimate/pose`` (``foxglove.PoseInFrame``) and a ``/tf`` frame
``base_link_estimate`` (``foxglove.FrameTransforms``), so Foxglove draws the estimate next to
``base_link``; Foxglove has no schema for these instruments, so each has a typed JSON schema
of its own: ``uwsim.Imu``, ``uwsim.Heading``, ``uwsim.Pressure``, ``uwsim.Dvl``,
``uwsim.PositionFix`` (USBL, GPS) and ``uwsim.NavigationEstimate`` (eta, nu, covariance).
Rerun: the estimated pose and trail under ``world/estimate``, fixes as points, and time series
``plots/navigation/<eta component>/{truth, estimate, upper, lower}`` (3 sigma) and the
sensors' readings under ``plots/sensors``.
"""

from __future__ import annotations

import numpy as np

from ..dynamics import frames
from .recording import FOXGLOVE_SCHEMAS

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_NUMS = {"type": "array", "items": {"type": "number"}}


def _schema(name: str, description: str, **properties) -> dict:
    return {"title": name, "type": "object", "description": description,
            "properties": {"timestamp": _TIME, "t_valid": {"type": "number"}, **properties}}


NAVIGATION_SCHEMAS = {
    "uwsim.Imu": _schema("uwsim.Imu", "IMU reading, body FRD: specific force (m/s^2) and angular rate (rad/s)",
                         specific_force=_NUMS, angular_rate=_NUMS),
    "uwsim.Heading": _schema("uwsim.Heading", "compass heading psi (rad, from north towards east)",
                             heading=_NUMS),
    "uwsim.Pressure": _schema("uwsim.Pressure", "gauge pressure (Pa) and the depth it gives (m) with the "
                              "scenario's water density", pressure={"type": "number"}, depth={"type": "number"}),
    "uwsim.Dvl": _schema("uwsim.Dvl", "DVL velocity (m/s, body FRD); mode 'bottom' (over ground) or 'water' "
                         "(relative to the water)", velocity=_NUMS, mode={"type": "string"}),
    "uwsim.PositionFix": _schema("uwsim.PositionFix", "position fix (m, NED; GPS: north, east) and its noise "
                                 "std per axis (m)", position=_NUMS, sigma=_NUMS),
    "uwsim.NavigationEstimate": _schema("uwsim.NavigationEstimate", "filter estimate: eta (m, rad), nu (m/s, "
                                        "rad/s), covariance of [eta, nu] (12x12, row major), NEES of the error",
                                        eta=_NUMS, nu=_NUMS, covariance=_NUMS, nees={"type": ["number", "null"]}),
}
SENSOR_TOPICS = {"imu": ("/navigation/imu", "uwsim.Imu"), "compass": ("/navigation/heading", "uwsim.Heading"),
                 "pressure": ("/navigation/pressure", "uwsim.Pressure"), "dvl": ("/navigation/dvl", "uwsim.Dvl"),
                 "usbl": ("/navigation/usbl", "uwsim.PositionFix"), "gps": ("/navigation/gps", "uwsim.PositionFix")}
"""Sensor -> (MCAP topic, schema name)."""


def _stamp(t: float) -> dict:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _quat_xyzw(R: np.ndarray) -> dict:
    w, x, y, z = frames.quat_from_rotation(R)
    return {"x": x, "y": y, "z": z, "w": w}


def reading_message(m, stamp=_stamp) -> dict:
    """The MCAP message of one sensor reading; ``stamp(t)`` gives its ``timestamp``."""
    v = np.asarray(m.value, dtype=float)
    base = {"timestamp": stamp(m.t_delivered), "t_valid": m.t_valid}
    if m.sensor == "imu":
        return base | {"specific_force": v[:3].tolist(), "angular_rate": v[3:].tolist()}
    if m.sensor == "compass":
        return base | {"heading": v.tolist()}
    if m.sensor == "pressure":
        return base | {"pressure": float(v[0]), "depth": float(v[1])}
    if m.sensor == "dvl":
        return base | {"velocity": v.tolist(), "mode": m.mode}
    return base | {"position": v.tolist(), "sigma": np.asarray(m.sigma, dtype=float).tolist()}


def log_mcap(recorder, t: float, step) -> None:
    """Write one control step's readings and estimate into a :class:`uwsim.app.recording.McapRecorder`."""
    for m in step.readings:
        topic, schema = SENSOR_TOPICS[m.sensor]
        recorder.add_topic(topic, schema, NAVIGATION_SCHEMAS[schema])
        recorder._write(topic, m.t_delivered, reading_message(m, recorder.stamp))
    R = frames.rotation_from_euler(*step.eta_hat[3:])
    pose = {"position": dict(zip("xyz", step.eta_hat[:3].tolist())), "orientation": _quat_xyzw(R)}
    recorder.add_topic("/navigation/estimate/pose", "foxglove.PoseInFrame", FOXGLOVE_SCHEMAS["foxglove.PoseInFrame"])
    stamp = recorder.stamp(t)
    recorder._write("/navigation/estimate/pose", t, {"timestamp": stamp, "frame_id": "ned", "pose": pose})
    q = pose["orientation"]
    recorder.log_transform(t, "ned", "base_link_estimate", step.eta_hat[:3], (q["x"], q["y"], q["z"], q["w"]))
    recorder.add_topic("/navigation/estimate", "uwsim.NavigationEstimate",
                       NAVIGATION_SCHEMAS["uwsim.NavigationEstimate"])
    recorder._write("/navigation/estimate", t, {
        "timestamp": stamp, "t_valid": t, "eta": step.eta_hat.tolist(), "nu": step.nu_hat.tolist(),
        "covariance": step.cov_eta_nu.ravel().tolist(), "nees": step.nees if np.isfinite(step.nees) else None})


ETA_NAMES = ("x", "y", "z", "phi", "theta", "psi")


def log_rerun(row, rr, t_ns: int, wall_ns: int, step) -> None:
    """Rows of one control step for :class:`uwsim.app.recording.RerunRecorder` (its ``row``)."""
    p_hat = step.eta_hat[:3].tolist()
    w, x, y, z = frames.quat_from_rotation(frames.rotation_from_euler(*step.eta_hat[3:]))
    row("world/estimate", rr.Transform3D, t_ns, wall_ns, translation=p_hat, quaternion=(x, y, z, w))
    row("world/estimate_trail", rr.Points3D, t_ns, wall_ns, positions=p_hat, radii=(0.05,), colors=(80, 200, 255))
    sigma = np.sqrt(np.maximum(np.diag(step.cov_eta_nu)[:6], 0.0))
    for i, name in enumerate(ETA_NAMES):
        truth, est = float(step.truth.eta_n[i]), float(step.eta_hat[i])
        for key, value in (("truth", truth), ("estimate", est), ("upper", est + 3 * sigma[i]),
                           ("lower", est - 3 * sigma[i])):
            row(f"plots/navigation/{name}/{key}", rr.Scalars, t_ns, wall_ns, scalars=(value,))
    for m in step.readings:
        if m.sensor in ("usbl", "gps"):
            pos = np.r_[m.value, step.eta_hat[2]] if m.sensor == "gps" else np.asarray(m.value)
            row(f"world/fixes/{m.sensor}", rr.Points3D, t_ns, wall_ns, positions=pos.tolist(), radii=(0.3,),
                colors=(255, 120, 0))
        else:
            for j, v in enumerate(np.atleast_1d(m.value)):
                row(f"plots/sensors/{m.sensor}/{m.mode or 'value'}_{j}", rr.Scalars, t_ns, wall_ns,
                    scalars=(float(v),))
