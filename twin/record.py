"""rerun recordings of a result: 3D scene, time series, events, metadata and a blueprint.

The recorder observes a finished :class:`twin.runner.Result` (or the partial result of a diverged
run) and never steers a simulation: every sample is decimated from the result's arrays and sent
with ``send_columns`` on a ``sim_time`` timeline in seconds. Data is SI inside the twin; the series
are converted to display units here, at the edge, and the unit is in each series name.

Entity layout (see :data:`SERIES`):
  /world/...               MJCF geometry, body poses, oil columns coloured by pressure, load arrow,
                           rotor turning with the motor angle, the pressure colour scale
  /signals/...             position, error, pressures, motor speed/torque/power, flows, load
  /controller/...          controller internals (ABSMC: s, u, errors, every estimate with its
                           nominal value)
  /events                  text logs: valves opening/closing, end stops, saturation, eq. 31,
                           divergence
  /meta                    static run metadata
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

import twin
from twin.runner import Result

BAR = 1e-5             # Pa -> bar
MM = 1e3               # m -> mm
RPM = 60.0             # rev/s -> rpm
L_PER_MIN = 6e4        # m^3/s -> L/min
KN = 1e-3              # N -> kN

#: Fixed pressure colour scale of the oil columns [bar] and its colour stops.
PRESSURE_SCALE_BAR = (0.0, 200.0)
_STOPS = np.array([[40, 60, 200], [40, 180, 220], [60, 200, 80], [240, 220, 40], [220, 40, 40]],
                  dtype=float)

FLOW_LABELS = {
    "q_pump_a": "pump A -> A", "q_pump_b": "B -> pump B", "q_pump_leak_a": "pump A leakage",
    "q_pump_leak_b": "pump B leakage", "q_check_a": "check valve -> A",
    "q_check_b": "check valve -> B", "q_relief_a": "relief A ->", "q_relief_b": "relief B ->",
    "q_leak_internal": "leakage A -> B", "q_leak_external_a": "leakage A -> out",
    "q_leak_external_b": "leakage B -> out", "q_drain_a": "pump A case drain",
    "q_drain_b": "pump B case drain",
}

#: Time-series entities: path -> [(series name, channel, factor)], in display units; the unit is
#: in the panel's title (:data:`PANEL_TITLES`), so the legends stay small.
SERIES: dict[str, list[tuple[str, str, float]]] = {
    "signals/position": [("y_d", "y_d", MM), ("x", "x", MM)],     # x drawn over y_d
    "signals/error": [("e = x - y_d", "e", MM)],
    "signals/pressure": [("p_A", "p_a", BAR), ("p_B", "p_b", BAR), ("p_acc", "p_acc", BAR)],
    "signals/velocity": [("v", "v", MM)],
    "signals/motor/speed": [("n_cmd", "n_cmd", RPM), ("n", "n", RPM)],
    "signals/motor/torque": [("T_motor", "torque_motor", 1.0), ("T_pumps", "torque_pumps", 1.0)],
    "signals/power": [("P_shaft", "power_shaft", 1.0)],
    "signals/flows": [(label, ch, L_PER_MIN) for ch, label in FLOW_LABELS.items()],
    "signals/load": [("F", "load", KN), ("F_hydraulic", "force_hydraulic", KN),
                     ("F_end_stop", "force_end_stop", KN), ("F_friction", "force_friction", KN)],
    # what the controller saw (only with a non-ideal sensor model)
    "signals/measured/position": [("x", "x", MM), ("x measured", "x_meas", MM)],
    "signals/measured/velocity": [("v", "v", MM), ("v estimated", "v_meas", MM)],
    "signals/measured/acceleration": [("a", "a", 1.0), ("a estimated", "a_meas", 1.0)],
    "signals/measured/pressure": [("p_A measured", "p_a_meas", BAR),
                                  ("p_B measured", "p_b_meas", BAR)],
}

#: Each plant panel's title, with the unit its series share ({unit}: the error's, see
#: :func:`error_unit`).
PANEL_TITLES = {
    "signals/position": "Position [mm]", "signals/error": "Tracking error [{unit}]",
    "signals/pressure": "Pressures [bar]", "signals/velocity": "Velocity [mm/s]",
    "signals/motor/speed": "Motor speed [rpm]", "signals/motor/command":
    "Raw command [rpm]", "signals/motor/torque": "Motor torque [N*m]",
    "signals/power": "Shaft power [W]", "signals/flows": "Flows [L/min]",
    "signals/load": "Load and forces [kN]", "signals/measured/position": "x measured [mm]",
    "signals/measured/velocity": "v estimated [mm/s]",
    "signals/measured/acceleration": "a estimated [m/s^2]",
    "signals/measured/pressure": "p measured [bar]",
}


def channel_values(result: Result, channel: str) -> np.ndarray | None:
    """A result channel, or ``nominal:<estimate>``: the controller's constant nominal value
    (from ``result.meta``) as a column; None when the result has neither."""
    if channel.startswith("nominal:"):
        nominal = result.meta.get("nominal_estimates", {})
        name = channel[len("nominal:"):]
        return np.full(len(result), float(nominal[name])) if name in nominal else None
    if channel.startswith("limited:"):          # limited:<limit>:<channel>, clipped to +-limit
        _, lim, name = channel.split(":", 2)
        return np.clip(result[name], -float(lim), float(lim)) if name in result else None
    return result[channel] if channel in result else None


def _values(result: Result, channel: str) -> np.ndarray:
    v = channel_values(result, channel)
    if v is None:
        raise KeyError(f"no channel {channel!r} in this result")
    return v


def error_unit(result: Result) -> tuple[str, float]:
    """The unit the tracking error reads in: um when it stays below 1 mm after the first
    second, mm otherwise."""
    if "e" not in result or len(result) == 0:
        return "mm", MM
    e = np.abs(result["e"][result.t >= min(1.0, float(result.t[-1]))])
    e = e[np.isfinite(e)]
    return ("um", 1e6) if e.size and e.max() < 1e-3 else ("mm", MM)


def series_for(result: Result, speed_limit_rev_per_s: float | None = None
               ) -> dict[str, list[tuple[str, str, float]]]:
    """The series this result has: the plant's (a reference adds y_d and e, in um or mm as
    :func:`error_unit` decides), then whatever the controller declared
    (``result.meta["controller_channels"]``, each a :class:`twin.control.base.Channel`):
    one panel ``controller/<panel>`` per declared panel, and each estimate beside its nominal
    value in ``controller/estimates/<name>``. With a drive's speed limit the speed panel shows
    the command the drive receives (limited) and the controller's raw command gets its own."""
    out: dict[str, list[tuple[str, str, float]]] = {}
    factor = error_unit(result)[1]
    table = dict(SERIES)
    table["signals/error"] = [("e = x - y_d", "e", factor)]
    if speed_limit_rev_per_s is not None and math.isfinite(speed_limit_rev_per_s):
        table["signals/motor/speed"] = [
            ("n_cmd to the drive", f"limited:{speed_limit_rev_per_s!r}:n_cmd", RPM),
            ("n", "n", RPM)]
        table["signals/motor/command"] = [("n_cmd from the controller", "n_cmd", RPM)]
    for path, items in table.items():
        have = [it for it in items if channel_values(result, it[1]) is not None]
        if any(it[1].endswith("_meas") for it in items) and not any(
                it[1].endswith("_meas") for it in have):
            continue                      # a measured-vs-true panel needs the measured value
        if have:
            out[path] = have
    for path, (_, items) in controller_panels(result).items():
        out[path] = items
    return out


def _unit_slug(unit: str) -> str:
    return unit.replace("/", "_per_").replace("*", "_").replace("^", "").replace(" ", "")


def controller_panels(result: Result) -> dict[str, tuple[str, list[tuple[str, str, float]]]]:
    """The controller's declared channels (``result.meta["controller_channels"]``, each a
    :class:`twin.control.base.Channel`) as panels: path -> (title with the unit, series).
    A declared panel whose channels share one display unit is ``controller/<panel>``; one that
    mixes units is split, one panel per unit (``controller/<panel>_<unit>``), so no axis
    carries two units; a panel of one series names it in the title (``errors: e3 [mm/s^2]``);
    each estimate is ``controller/estimates/<name>``, beside its nominal value."""
    chans = [ch for ch in result.meta.get("controller_channels", ()) if ch.name in result]
    units: dict[str, list[str]] = {}
    for ch in chans:
        if not ch.estimate and ch.display[0] not in units.setdefault(ch.panel, []):
            units[ch.panel].append(ch.display[0])
    out: dict[str, tuple[str, list[tuple[str, str, float]]]] = {}
    panel_of: dict[str, tuple[str, str]] = {}
    for ch in chans:
        unit, factor = ch.display
        if ch.estimate:
            items = [(ch.label or ch.name, ch.name, factor)]
            if channel_values(result, f"nominal:{ch.name}") is not None:
                items.append(("nominal", f"nominal:{ch.name}", factor))
            out[f"controller/estimates/{ch.name}"] = (ch.title, items)
            continue
        split = len(units[ch.panel]) > 1
        path = f"controller/{ch.panel}" + (f"_{_unit_slug(unit)}" if split else "")
        out.setdefault(path, (f"controller: {ch.panel} [{unit}]", []))[1].append(
            (ch.label or ch.name, ch.name, factor))
        panel_of[path] = (ch.panel, unit)
    for path, (panel, unit) in panel_of.items():       # one series: its name in the title
        items = out[path][1]
        if len(items) == 1:
            label = items[0][0]
            name = label if label.startswith(panel) else f"{panel}: {label}"
            out[path] = (f"{name} [{unit}]", items)
    return out


def pressure_scale_bar(result: Result) -> tuple[float, float]:
    """The oil colour scale of a run [bar]: its chamber pressures' range, widened to whole
    multiples of 5 bar (at least 5 bar wide); the fixed PRESSURE_SCALE_BAR without rows."""
    if len(result) == 0:
        return PRESSURE_SCALE_BAR
    p = np.concatenate([result["p_a"], result["p_b"]]) * BAR
    p = p[np.isfinite(p)]
    if p.size == 0:
        return PRESSURE_SCALE_BAR
    lo, hi = 5.0 * math.floor(p.min() / 5.0), 5.0 * math.ceil(p.max() / 5.0)
    return lo, max(hi, lo + 5.0)


def pressure_colors(p_Pa: np.ndarray, scale_bar: tuple[float, float] = PRESSURE_SCALE_BAR
                    ) -> np.ndarray:
    """RGBA uint8 colours of pressures on the scale [bar] (clipped at its ends)."""
    lo, hi = scale_bar
    u = np.clip((np.asarray(p_Pa) * BAR - lo) / (hi - lo), 0.0, 1.0) * (len(_STOPS) - 1)
    i = np.minimum(u.astype(int), len(_STOPS) - 2)
    f = (u - i)[:, None]
    rgb = _STOPS[i] * (1.0 - f) + _STOPS[i + 1] * f
    return np.column_stack([rgb, np.full(len(u), 230.0)]).astype(np.uint8)


def stride_for(result: Result, rate_hz: float) -> int:
    """Every how many result rows one sample at ``rate_hz`` is taken."""
    if len(result) < 2:
        return 1
    dt = float(result.t[1] - result.t[0])
    return max(1, int(round(1.0 / (rate_hz * dt))))


# -- events ----------------------------------------------------------------------------------------

#: Switches closer than this [s] belong to one interval of an event (a chattering valve).
EVENT_MERGE_S = 0.01


def _intervals(t: np.ndarray, on: np.ndarray, what: str) -> list[tuple[float, str, str]]:
    """One event per interval in which ``on`` holds, at its start: "<what> from t0 to t1 s"
    with the number of switches when intervals closer than EVENT_MERGE_S were merged; every
    interval is listed (never capped)."""
    if not on.size or not on.any():
        return []
    x = on.astype(np.int8)
    starts = [int(i) for i in np.nonzero(np.diff(x) == 1)[0] + 1]
    ends = [int(i) for i in np.nonzero(np.diff(x) == -1)[0] + 1]
    if on[0]:
        starts.insert(0, 0)
    if on[-1]:
        ends.append(len(on) - 1)
    merged: list[list[float]] = []          # [t0, t1, switches]
    for a, b in zip(starts, ends, strict=True):
        t0, t1 = float(t[a]), float(t[b])
        if merged and t0 - merged[-1][1] < EVENT_MERGE_S:
            merged[-1][1] = t1
            merged[-1][2] += 1
        else:
            merged.append([t0, t1, 1])
    out = []
    for t0, t1, n in merged:
        count = f" ({int(n)} switches)" if n > 1 else ""
        out.append((t0, "INFO", f"{what} from {t0:.4f} s to {t1:.4f} s{count}"))
    return out


def events(result: Result, *, torque_limit_Nm: float | None, speed_limit_rev_per_s: float | None,
           stability: str | None = None, diverged: str | None = None,
           diverged_at_s: float | None = None, mechanism: Any = None
           ) -> list[tuple[float, str, str]]:
    """Events of a run: valves, end stops, saturation, eq. 31, divergence, and a mechanism's
    payload picked up (``attach_s`` > 0) and set down (``release_s``) within the run; sorted by
    time."""
    t = result.t
    ev: list[tuple[float, str, str]] = []
    open_flow = 1e-7        # m^3/s (0.006 L/min): a valve passing more than this is open
    for ch, label in (("q_check_a", "check valve A"), ("q_check_b", "check valve B"),
                      ("q_relief_a", "relief valve A"), ("q_relief_b", "relief valve B")):
        ev += _intervals(t, result[ch] > open_flow, f"{label} open")
    x = result["x"]
    stop = np.abs(result["force_end_stop"]) > 1.0
    ev += _intervals(t, stop & (x < 0.5 * np.max(x) + 1e-9), "on the retracted end stop")
    ev += _intervals(t, stop & (x >= 0.5 * np.max(x) + 1e-9), "on the extended end stop")
    if torque_limit_Nm is not None:
        ev += _intervals(t, np.abs(result["torque_motor"]) >= torque_limit_Nm * (1 - 1e-9),
                         "motor torque saturated")
    if speed_limit_rev_per_s is not None:
        ev += _intervals(t, np.abs(result["n_cmd"]) > speed_limit_rev_per_s,
                         "speed command saturated")
    if mechanism is not None and getattr(mechanism, "model", "cylinder") != "cylinder":
        kg = float(getattr(mechanism, "payload_kg", 0.0))
        for at, what in ((getattr(mechanism, "attach_s", 0.0), "picked up"),
                         (getattr(mechanism, "release_s", 0.0), "set down")):
            if kg > 0.0 and 0.0 < at <= float(t[-1]):
                ev.append((float(at), "INFO", f"payload ({kg:g} kg) {what} at {at:g} s"))
    if stability is not None:
        ev.append((0.0, "WARN" if stability.startswith("warning") else "INFO", stability))
    if diverged is not None:
        ev.append((float(diverged_at_s if diverged_at_s is not None else t[-1]), "ERROR",
                   diverged))
    ev.sort(key=lambda e: e[0])
    return ev


# -- the scene ------------------------------------------------------------------------------------

_Z_TO_X = [0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)]     # xyzw: rotate +z onto +x


def _quat_xyzw(q_wxyz: Sequence[float]) -> list[float]:
    return [float(q_wxyz[1]), float(q_wxyz[2]), float(q_wxyz[3]), float(q_wxyz[0])]


def _log_geoms(rec: rr.RecordingStream, model: mujoco.MjModel) -> None:
    """One static entity per geom under its body: local transform and primitive."""
    for g in range(model.ngeom):
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g]))
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        if not body:
            continue        # world-body geoms (the floor) are not drawn
        path = f"world/{body}/{name}"
        mat = int(model.geom_matid[g])
        rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
        color = [int(255 * c) for c in rgba]
        rec.log(path, rr.Transform3D(translation=model.geom_pos[g],
                                     quaternion=rr.Quaternion(xyzw=_quat_xyzw(model.geom_quat[g]))),
                static=True)
        size = model.geom_size[g]
        kind = int(model.geom_type[g])
        prim: rr.Cylinders3D | rr.Capsules3D | rr.Boxes3D
        if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            prim = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color],
                                  fill_mode="solid")
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            prim = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]],
                                 translations=[[0, 0, -size[1]]], colors=[color])
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            prim = rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
        else:
            continue
        rec.log(path, prim, static=True)


def _body_poses(model: mujoco.MjModel, xs: np.ndarray
                ) -> dict[str, tuple[np.ndarray, list[Any]]]:
    """World pose of every body as a function of the slide position x (it is affine in x)."""
    data = mujoco.MjData(model)
    poses = {}
    mujoco.mj_kinematics(model, data)
    p0 = data.xpos.copy()
    q0 = data.xquat.copy()
    data.qpos[int(model.joint("slide").qposadr[0])] = 1.0
    mujoco.mj_kinematics(model, data)
    axis = data.xpos - p0
    for b in range(1, model.nbody):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        poses[name] = (p0[b][None, :] + xs[:, None] * axis[b][None, :], _quat_xyzw(q0[b]))
    return poses


def _mechanism_poses(model: mujoco.MjModel, xs: np.ndarray, ts: np.ndarray,
                     mechanism: Any) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World pose of every body at every frame for a linkage (model/boom.xml): the joints
    closed around the slide position x (twin/boom.py), the payload on its stand until
    mechanism.attach_s, on the hook until release_s, then where it was set down."""
    from twin.boom import BoomGeometry, set_pose
    geometry = BoomGeometry.of(model)
    data = mujoco.MjData(model)
    has_payload = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "payload")) >= 0
    attach = getattr(mechanism, "attach_s", 0.0)
    release = getattr(mechanism, "release_s", 0.0) or math.inf
    if has_payload:
        adr = int(model.joint("payload").qposadr[0])
        theta = math.radians(getattr(mechanism, "pick_angle_deg", 0.0))
        set_pose(model, data, geometry, min(max(geometry.length(theta) - geometry.l_min, 0.0),
                                            float(model.jnt_range[model.joint("slide").id][1])))
        mujoco.mj_kinematics(model, data)
        parked = (data.site("hook").xpos.copy(), data.body("boom").xquat.copy())
    n = len(xs)
    pos = np.zeros((model.nbody, n, 3))
    quat = np.zeros((model.nbody, n, 4))
    for i in range(n):
        set_pose(model, data, geometry, float(xs[i]))
        mujoco.mj_kinematics(model, data)
        if has_payload:
            hooked = attach <= ts[i] < release
            if hooked:
                data.qpos[adr:adr + 3] = data.site("hook").xpos
                data.qpos[adr + 3:adr + 7] = data.body("boom").xquat
            elif ts[i] >= release and i > 0:
                pass                                 # stays where it was set down
            else:
                data.qpos[adr:adr + 3], data.qpos[adr + 3:adr + 7] = parked
            mujoco.mj_kinematics(model, data)
        pos[:, i] = data.xpos
        quat[:, i] = data.xquat[:, [1, 2, 3, 0]]
    return {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b): (pos[b], quat[b])
            for b in range(1, model.nbody)}


def _chamber_geometry(model: mujoco.MjModel) -> tuple[float, float, float, float, float]:
    """(cap face, head face, piston half-thickness, piston offset, bore radius), barrel frame."""
    tube = model.geom("barrel_tube")
    disc = model.geom("piston_disc")
    cap = float(tube.pos[0] - tube.size[1])
    head = float(tube.pos[0] + tube.size[1])
    return cap, head, float(disc.size[1]), float(model.body("piston").pos[0]), float(disc.size[0])


def _log_scene(rec: rr.RecordingStream, model: mujoco.MjModel, result: Result, stride: int,
               idx_t: np.ndarray, mechanism: Any = None,
               scale: tuple[float, float] = PRESSURE_SCALE_BAR) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_geoms(rec, model)
    x = result["x"][::stride]
    idx = [rr.TimeColumn("sim_time", duration=idx_t)]
    if int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "boom")) >= 0:
        # a linkage: bodies turn as well as move; the oil columns are drawn in the barrel
        for body, (b_pos, b_quat) in _mechanism_poses(model, x, idx_t, mechanism).items():
            rec.send_columns(f"world/{body}", indexes=idx, columns=rr.Transform3D.columns(
                translation=b_pos, quaternion=b_quat))
        _log_oil(rec, model, result, stride, idx, x, scale)
        return
    for body, (pos, quat) in _body_poses(model, x).items():
        if np.ptp(pos, axis=0).max() > 0.0:
            rec.send_columns(f"world/{body}", indexes=idx,
                             columns=rr.Transform3D.columns(translation=pos))
            rec.log(f"world/{body}", rr.Transform3D.from_fields(
                quaternion=rr.Quaternion(xyzw=quat)), static=True)
        else:
            rec.log(f"world/{body}", rr.Transform3D(translation=pos[0],
                                                    quaternion=rr.Quaternion(xyzw=quat)),
                    static=True)
    _log_oil(rec, model, result, stride, idx, x, scale)
    _log_drive(rec, result, stride, idx, len(x))
    # the pressure scale of this run, labelled, beside the cylinder
    lo_bar, hi_bar = scale
    marks = np.linspace(lo_bar, hi_bar, 5)
    colors = pressure_colors(marks / BAR, scale)
    rec.log("world/pressure_scale", rr.Boxes3D(
        centers=[[-0.12, 0.0, 0.3 + 0.06 * i] for i in range(5)],
        half_sizes=[[0.02, 0.02, 0.025]] * 5, colors=colors, fill_mode="solid"), static=True)
    rec.log("world/pressure_scale/labels", rr.Points3D(     # the labels beside the boxes
        [[-0.21, 0.0, 0.3 + 0.06 * i] for i in range(5)], radii=0.001, colors=colors,
        labels=[f"{m:.0f} bar" for m in marks], show_labels=True), static=True)
    # a grey ghost of the load block where y_d wants it
    if "y_d" in result:
        pos_d, quat_d = _body_poses(model, result["y_d"][::stride])["load"]
        half = model.geom("load_block").size
        rec.log("world/y_d_ghost", rr.Boxes3D(half_sizes=[half * 1.02], colors=[[200, 200, 200,
                                                                                 60]],
                                              fill_mode="solid"), static=True)
        rec.send_columns("world/y_d_ghost", indexes=idx,
                         columns=rr.Transform3D.columns(translation=pos_d))
    # load force arrow at the load block, against extension for F > 0
    load_pos, _ = _body_poses(model, x)["load"]
    block = float(model.geom("load_block").size[0])
    n = len(x)
    origins = load_pos + np.array([block + 0.25, 0.0, 0.0])
    vectors = np.column_stack([-0.25 * result["load"][::stride] / 14000.0, np.zeros(n),
                               np.zeros(n)])
    rec.send_columns("world/load_force", indexes=idx, columns=rr.Arrows3D.columns(
        origins=origins, vectors=vectors))


def _log_oil(rec: rr.RecordingStream, model: mujoco.MjModel, result: Result, stride: int,
             idx: list[Any], x: np.ndarray,
             scale: tuple[float, float] = PRESSURE_SCALE_BAR) -> None:
    """The oil columns in the barrel's frame: chamber A from the cap face to the piston, B from
    the piston to the head, coloured by their pressures."""
    cap, head, half, offset, radius = _chamber_geometry(model)
    face_a = offset + x - half
    face_b = offset + x + half
    n = len(x)
    for name, lo, hi, ch in (("a", np.full(n, cap), face_a, "p_a"),
                             ("b", face_b, np.full(n, head), "p_b")):
        length = np.maximum(hi - lo, 1e-4)
        centers = np.column_stack([np.zeros(n), np.zeros(n), 0.5 * (lo + hi)])
        path = f"world/barrel/oil/{name}"
        rec.log(path, rr.Transform3D(quaternion=rr.Quaternion(xyzw=_Z_TO_X)), static=True)
        rec.log(path, rr.Cylinders3D.from_fields(radii=[0.98 * radius], fill_mode="solid"),
                static=True)
        rec.send_columns(path, indexes=idx, columns=rr.Cylinders3D.columns(
            lengths=length, centers=centers, colors=pressure_colors(result[ch][::stride], scale)))


def _log_drive(rec: rr.RecordingStream, result: Result, stride: int, idx: list[Any],
               n: int) -> None:
    """The load arrow's style and the power unit's turning rotor (model/ddh.xml)."""
    rec.log("world/load_force", rr.Arrows3D.from_fields(colors=[[255, 200, 0]],
                                                         labels=["F (14 kN = 0.25 m)"]),
            static=True)
    # rotor: the motor angle turns markers on the shaft of the power unit
    dt = float(result.t[1] - result.t[0]) if len(result) > 1 else 0.0
    angle = 2.0 * math.pi * np.cumsum(result["n"]) * dt
    th = angle[::stride]
    quats = np.column_stack([np.sin(0.5 * th), np.zeros(n), np.zeros(n), np.cos(0.5 * th)])
    rec.send_columns("world/power_unit/rotor", indexes=idx,
                     columns=rr.Transform3D.columns(quaternion=quats))
    rec.log("world/power_unit/rotor/markers", rr.Boxes3D(
        centers=[[0.09, 0.0, 0.062], [0.23, 0.0, 0.047], [0.315, 0.0, 0.042]],
        half_sizes=[[0.01, 0.012, 0.006]] * 3, colors=[[240, 240, 240]], fill_mode="solid"),
        static=True)


# -- writing -------------------------------------------------------------------------------------

#: Fixed colours of the series that share a panel (RGB); the rest take the viewer's.
SERIES_COLORS = {"p_a": (220, 60, 50), "p_b": (60, 110, 220), "p_acc": (150, 150, 150),
                 "x": (60, 110, 220), "y_d": (150, 150, 150), "n": (60, 110, 220),
                 "torque_motor": (220, 60, 50), "torque_pumps": (60, 110, 220)}
ESTIMATE_COLOR, NOMINAL_COLOR, TRUE_COLOR = (230, 140, 30), (150, 150, 150), (60, 110, 220)
SPARE_COLORS = [(80, 180, 80), (200, 120, 220), (230, 200, 60), (60, 200, 200)]


def series_colors(items: list[tuple[str, str, float]]) -> list[tuple[int, int, int]] | None:
    """The fixed colours of a panel's series, or None to leave them to the viewer: the plant's
    own (:data:`SERIES_COLORS`); a measured or estimated value orange beside its true value
    (in the true value's colour alone); an adaptive estimate orange beside its nominal value in
    grey; the limited speed command red."""
    names = {ch for _, ch, _ in items}
    cols = []
    for _, ch, _ in items:
        if ch.startswith("nominal:"):
            cols.append(NOMINAL_COLOR)
        elif ch.endswith("_meas"):
            true = ch[:-len("_meas")]
            cols.append(ESTIMATE_COLOR if true in names
                        else SERIES_COLORS.get(true, ESTIMATE_COLOR))
        elif f"{ch}_meas" in names:
            cols.append(TRUE_COLOR)
        elif ch in SERIES_COLORS:
            cols.append(SERIES_COLORS[ch])
        elif ch.startswith("limited:"):
            cols.append((220, 60, 50))
        else:
            cols.append(ESTIMATE_COLOR if f"nominal:{ch}" in names else (0, 0, 0))
    if all(c == (0, 0, 0) for c in cols):
        return None
    spare = iter(SPARE_COLORS * len(cols))         # the rest of a panel with fixed colours
    return [next(spare) if c == (0, 0, 0) else c for c in cols]


def whole_time(t0: float, t1: float) -> Any:
    """A plot's time axis opening on ``t0..t1`` [s], the whole run: the viewer's own default
    shows about a minute around the time cursor, so a 200 s run would open on its first 30 s
    (seen), and a diverged run's rows would fill the axis as if they were the whole run."""
    return rrb.TimeAxis(view_range=rr.TimeRange(start=rr.TimeRangeBoundary.absolute(seconds=t0),
                                                end=rr.TimeRangeBoundary.absolute(seconds=t1)))

#: The event log's columns: its time, level and text (the entity path is always /events).
EVENT_COLUMNS = rrb.archetypes.TextLogColumns(
    timeline_columns=[rrb.encodings.TimelineColumn("sim_time")],
    text_log_columns=[rrb.encodings.TextLogColumn("EntityPath", visible=False),
                      rrb.encodings.TextLogColumn("LogLevel"),
                      rrb.encodings.TextLogColumn("Body")])


def camera(model: mujoco.MjModel | None) -> Any:
    """A first-open 3D camera that frames the whole machine (the slide and its power unit,
    or the boom with its payload)."""
    if model is not None and int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT,
                                                   "boom")) >= 0:
        return rrb.archetypes.EyeControls3D(position=[0.85, -3.0, 1.3],
                                            look_target=[0.85, 0.0, 0.8])
    return rrb.archetypes.EyeControls3D(position=[0.41, -1.52, 0.78],
                                        look_target=[0.41, -0.1, 0.15])


#: The window the legend placement assumes [points] (the README's screenshots' size), the
#: size of one plot of a run layout in it (4 x 5 panels; run_grid gives each layout its own),
#: and of a legend's row and character there.
WINDOW_PT = (1600.0, 1000.0)
RUN_PLOT_PT = (232.0, 140.0)
LEGEND_ROW_PT, LEGEND_CHAR_PT, LEGEND_PAD_PT = 19.0, 5.5, 40.0
#: The least distance between two labelled grid lines of a plot's axis in the viewer [points]
#: (seen: 22.4 labelled, 21.1 faded, 20 not).
LABEL_GAP_PT = 22.0
#: The margin of a plot's y range either side of its data, as a share of their span.
AXIS_PAD = 0.03
#: The least share of a plot's y range its data span when the range grows to free a legend.
MIN_DATA_SHARE = 0.4
_CORNERS = ("LeftTop", "RightTop", "LeftBottom", "RightBottom")


def axis_range(lo: float, hi: float, plot_h_pt: float) -> tuple[float, float, float]:
    """The y range a plot of ``plot_h_pt`` points shows ``[lo, hi]`` on so that its axis has
    at least two labels, and the labelled step: ``(a, b, step)``.

    The viewer labels its grid lines at powers of ten only, and only those ``LABEL_GAP_PT``
    apart. The step is the smallest power of ten whose lines are that far apart once the range
    reaches a second line (the nearer one, where the data cross only one); the range is the
    data's so widened, with up to ``AXIS_PAD`` of its span either side as long as the step
    stays labelled (``-7.4..1.9`` mm on 142 points becomes about ``-10.3..2.2``, step 10).
    Constant data get a span of 20 % of their value (1 about zero)."""
    if not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(hi - lo)):
        return lo, hi, math.nan                 # (the viewer's own range then)
    if hi <= lo:
        half = 0.1 * abs(hi) if hi != 0.0 else 0.5
        lo, hi = lo - half, hi + half
    k = math.floor(math.log10(hi - lo)) - 1
    while True:
        step = 10.0 ** k
        first, last = math.ceil(lo / step), math.floor(hi / step)     # lines inside
        a, b = lo, hi
        if last == first:                 # one labelled line: reach the nearer next one
            below, above = (first - 1) * step, (first + 1) * step
            if lo - below <= above - hi:
                a = below
            else:
                b = above
        elif last < first:                # none: reach the two around the range
            a, b = math.floor(lo / step) * step, math.ceil(hi / step) * step
        widest = step * plot_h_pt / LABEL_GAP_PT
        if b - a <= widest:
            pad = min(AXIS_PAD * (hi - lo), 0.5 * (widest - (b - a)))
            return a - pad, b + pad, step
        k += 1


def _free(window: np.ndarray, box: tuple[float, float, float, float]) -> bool:
    eps = 1e-9 * max(abs(box[3] - box[2]), 1e-300)
    return not np.any((window > box[2] + eps) & (window < box[3] - eps))


def legend_size(names: Sequence[str], plot_pt: tuple[float, float] = RUN_PLOT_PT
                ) -> tuple[float, float]:
    """A legend's box as fractions of its plot: (width, height), for ``len(names)`` rows as
    wide as the longest name."""
    return (min(0.95, (LEGEND_CHAR_PT * max(len(n) for n in names) + LEGEND_PAD_PT)
                / plot_pt[0]),
            min(0.8, (LEGEND_ROW_PT * len(names) + 12.0) / plot_pt[1]))


def legend_box(t0: float, t1: float, y_range: tuple[float, float], names: Sequence[str],
               corner: str, plot_pt: tuple[float, float] = RUN_PLOT_PT
               ) -> tuple[float, float, float, float]:
    """The part of a plot of times ``t0..t1`` and ``y_range`` that a legend of ``names`` in
    ``corner`` covers: (t from, t to, y from, y to)."""
    w, h = legend_size(names, plot_pt)
    a, b = y_range
    ts = (t0, t0 + w * (t1 - t0)) if corner.startswith("Left") else (t1 - w * (t1 - t0), t1)
    ys = (b - h * (b - a), b) if corner.endswith("Top") else (a, a + h * (b - a))
    return ts[0], ts[1], ys[0], ys[1]


def legend_layout(t: np.ndarray, columns: Sequence[np.ndarray], names: Sequence[str],
                  plot_pt: tuple[float, float] = RUN_PLOT_PT
                  ) -> tuple[str, tuple[float, float] | None]:
    """Where a panel's legend goes so that it covers no data, and the y range:
    ``(corner, y_range)``.

    The y range is :func:`axis_range` of the data. The legend covers :func:`legend_box`. Of the
    four corners (LeftTop, RightTop, LeftBottom, RightBottom, in that order on ties) the one
    whose box needs the least head room (or foot room) added to the range to hold no sample
    wins, and the range gets that room, as long as its axis keeps the same labelled step, or
    the next one while the data still span ``MIN_DATA_SHARE`` of the range. When no corner can
    be freed so, the legend goes where it covers the fewest samples and the range stays. No
    names: just the range. No finite data: (LeftTop, None)."""
    t = np.asarray(t, dtype=float)
    vals = [np.asarray(c, dtype=float) for c in columns]
    finite = np.concatenate([v[np.isfinite(v)] for v in vals]) if vals else np.zeros(0)
    if t.size < 2 or finite.size == 0:
        return "LeftTop", None
    d_lo, d_hi = float(finite.min()), float(finite.max())
    lo, hi, step = axis_range(d_lo, d_hi, plot_pt[1])
    if not math.isfinite(step):
        return "LeftTop", None
    if not names:
        return "LeftTop", (lo, hi)
    h = legend_size(names, plot_pt)[1]
    t0, t1 = float(t[0]), float(t[-1])
    freed: list[tuple[float, str, tuple[float, float]]] = []
    inside: list[tuple[int, str]] = []
    for corner in _CORNERS:
        t_a, t_b, y_a, y_b = legend_box(t0, t1, (lo, hi), names, corner, plot_pt)
        window = np.concatenate([v[(t >= t_a) & (t <= t_b)] for v in vals])
        window = window[np.isfinite(window)]
        inside.append((int(np.count_nonzero((window > y_a) & (window < y_b))), corner))
        a, b = lo, hi
        if window.size and corner.endswith("Top"):     # box's lower edge above the data
            b = max(hi, (float(window.max()) - h * lo) / (1.0 - h))
        elif window.size:                               # its upper edge below them
            a = min(lo, (float(window.min()) - h * hi) / (1.0 - h))
        if (a, b) != (lo, hi):
            a, b, s = axis_range(a, b, plot_pt[1])
            if corner.endswith("Top"):                 # the pad moved the far end: again
                b = max(b, (float(window.max()) - h * a) / (1.0 - h))
            else:
                a = min(a, (float(window.min()) - h * b) / (1.0 - h))
            if (b - a) * LABEL_GAP_PT > s * plot_pt[1] * (1 + 1e-12) or not (
                    s == step or (s == 10.0 * step and d_hi - d_lo >= MIN_DATA_SHARE * (b - a))):
                continue
        if _free(window, legend_box(t0, t1, (a, b), names, corner, plot_pt)):
            freed.append((b - a, corner, (a, b)))
    if freed:
        best = min(freed, key=lambda f: f[0])           # min keeps the first on ties
        return best[1], best[2]
    return min(inside)[1], (lo, hi)


def _legend(t: np.ndarray | None, columns: Sequence[np.ndarray], names: Sequence[str],
            plot_pt: tuple[float, float] = RUN_PLOT_PT) -> dict[str, Any]:
    """The TimeSeriesView arguments of :func:`legend_layout` (without data: a legend top left
    and the viewer's own range); fewer than two names: no legend."""
    shown = len(names) > 1
    if t is None:
        return {"plot_legend": rrb.PlotLegend(corner=rrb.components.Corner2D.LeftTop,
                                              visible=shown)}
    corner, y_range = legend_layout(t, columns, names if shown else (), plot_pt)
    out: dict[str, Any] = {"plot_legend": rrb.PlotLegend(
        corner=getattr(rrb.components.Corner2D, corner), visible=shown)}
    if y_range is not None:
        out["axis_y"] = rrb.ScalarAxis(range=y_range, zoom_lock=False)
    return out


#: The plant's panels of a run layout, in their order (those the result has).
PLANT_PANELS = ("signals/position", "signals/error", "signals/pressure", "signals/motor/speed",
                "signals/motor/command", "signals/motor/torque", "signals/flows", "signals/load")


def panel_paths(series: dict[str, list[tuple[str, str, float]]]) -> list[str]:
    """The series a run layout shows, one panel each, in order: the plant's that the result
    has, what the controller saw (with a sensor model), the controller's panels, its
    estimates."""
    return ([p for p in PLANT_PANELS if p in series]
            + [p for p in series if p.startswith("signals/measured/")]
            + [p for p in series if p.startswith("controller/") and "/estimates/" not in p]
            + [p for p in series if "/estimates/" in p])


def run_grid(series: dict[str, list[tuple[str, str, float]]]
             ) -> tuple[int, tuple[float, float]]:
    """The run layout's plot grid for these series: (columns, one plot's size [points] in the
    ``WINDOW_PT`` window), the grid taking 2/3 of its width."""
    n_panels = len(panel_paths(series))
    columns = 4 if n_panels > 12 else 3
    return columns, (WINDOW_PT[0] * 2 / 3 / columns - 35.0,
                     (WINDOW_PT[1] - 60.0) / -(-n_panels // columns) - 45.0)


def blueprint(series: dict[str, list[tuple[str, str, float]]], result: Result, *,
              scale_bar: tuple[float, float] = PRESSURE_SCALE_BAR,
              model: mujoco.MjModel | None = None, rated_torque_Nm: float | None = None,
              place_legends: bool = True, stride: int = 1,
              time_range: tuple[float, float] | None = None, has_events: bool = True
              ) -> rrb.Blueprint:
    """The layout stored in the file: the scene and events left, one panel per quantity right
    (the unit in its title), every controller panel and estimate visible (no tabs), side panels
    and time panel collapsed. Each legend is placed where it covers none of ``result``'s data
    (:func:`legend_layout`); ``place_legends=False`` (a live stream's first layout, sent before
    the data) puts them top left. ``stride``: the rows the recording's series hold (every
    ``stride``-th), which the ranges and legends are fitted to. ``time_range`` [s]: what every
    plot's time axis opens on (:func:`whole_time`; the run's whole duration). ``has_events``:
    whether the run has events (their log is shown only then; a layout names only what its
    recording holds)."""
    t = result.t[::stride] if place_legends and len(result) > 1 else None
    time_axis = None if time_range is None else whole_time(*time_range)
    columns, plot_pt = run_grid(series)

    def legend(path: str, shown: bool = True, extra: Sequence[tuple[str, float]] = ()
               ) -> dict[str, Any]:
        items = series.get(path, [])
        cols = ([] if t is None else [_values(result, ch)[::stride] * f for _, ch, f in items]
                + [np.full(len(t), v) for _, v in extra])
        names = [n for n, *_ in items] + [n for n, _ in extra] if shown else []
        return _legend(t, cols, names, plot_pt)

    def view(path: str, name: str | None = None, shown: bool = True) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name or PANEL_TITLES[path], origin="/" + path,
                                  axis_x=time_axis, **legend(path, shown))

    titles = {p: title for p, (title, _) in controller_panels(result).items()}
    titles["signals/error"] = PANEL_TITLES["signals/error"].format(unit=error_unit(result)[0])
    no_legend = ("signals/error", "signals/motor/command", "signals/flows")
    panels = []
    for p in panel_paths(series):
        if p == "signals/motor/torque":             # with the rated torque beside it
            rated = () if rated_torque_Nm is None else (("rated", rated_torque_Nm),)
            panels.append(rrb.TimeSeriesView(
                name=PANEL_TITLES[p], origin="/signals/motor", axis_x=time_axis,
                contents=["/signals/motor/torque"] + (["/signals/motor/torque_rated"]
                                                      if rated else []),
                **legend(p, extra=rated)))
        else:
            panels.append(view(p, titles.get(p), shown=p not in no_legend))
    lo, hi = scale_bar
    log = rrb.TextLogView(name="Events", origin="/events", columns=EVENT_COLUMNS)
    time_panel = rrb.TimePanel(timeline="sim_time", play_state="paused", state="collapsed")
    if len(result) == 0:                 # diverged before its first row: the event alone
        return rrb.Blueprint(log, time_panel, collapse_panels=True)
    ghost = "; grey ghost: y_d" if "y_d" in result else ""
    scene = rrb.Spatial3DView(name=f"Scene (oil colour: {lo:g} to {hi:g} bar, this run{ghost})",
                              origin="/world", eye_controls=camera(model))
    left = rrb.Vertical(scene, log, row_shares=[3, 2]) if has_events else rrb.Vertical(scene)
    return rrb.Blueprint(
        rrb.Horizontal(left, rrb.Grid(*panels, grid_columns=columns), column_shares=[1, 2]),
        time_panel, collapse_panels=True)


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, (list, tuple)):
        out[prefix] = json.dumps(list(value))
    elif value is None:
        out[prefix] = "none"
    else:
        out[prefix] = value


def run_time_range(result: Result, metadata: dict[str, Any]) -> tuple[float, float] | None:
    """The time a run's plots open on [s]: from its first row to the end of its scenario's
    duration (a diverged or still running run's rows stop earlier), or to its last row."""
    if len(result) == 0:
        return None
    t0, t1 = float(result.t[0]), float(result.t[-1])
    duration = metadata.get("duration_s")
    if isinstance(duration, (int, float)) and math.isfinite(duration):
        t1 = max(t1, float(duration))
    return (t0, t1) if t1 > t0 else None


def write(path: str | Path, result: Result, *, model: mujoco.MjModel,
          metadata: dict[str, Any], series_hz: float = 1000.0, scene_hz: float = 50.0,
          torque_limit_Nm: float | None = None, speed_limit_rev_per_s: float | None = None,
          rated_torque_Nm: float | None = None,
          stability: str | None = None, diverged: str | None = None,
          diverged_at_s: float | None = None, recording_id: str | None = None,
          mechanism: Any = None, sink: Any = None, stream: LiveStream | None = None) -> Path:
    """Write ``result`` as an .rrd file at ``path`` (one recording; blueprint stored in it),
    or hand it to ``sink(rec, layout)`` (a live viewer), or finish a ``stream`` that already
    sent the first rows of its series while the run went.

    The drive's limits (when given) make saturation events; ``rated_torque_Nm`` (when given) is
    drawn beside the motor torque."""
    path = Path(path)
    scale = pressure_scale_bar(result)
    stride = stride_for(result, series_hz) if len(result) else 1
    span = run_time_range(result, metadata)
    ev = events(result, torque_limit_Nm=torque_limit_Nm,
                speed_limit_rev_per_s=speed_limit_rev_per_s, stability=stability,
                diverged=diverged, diverged_at_s=diverged_at_s,
                mechanism=mechanism) if len(result) else []
    if diverged is not None and not len(result):
        ev = [(float(diverged_at_s or 0.0), "ERROR", diverged)]
    first = 0
    if stream is not None and stream.rec is not None:
        rec, series, first = stream.rec, stream.series, stream.sent
        rec.send_blueprint(blueprint(series, result, scale_bar=scale, model=model,
                                     rated_torque_Nm=rated_torque_Nm, stride=stride,
                                     time_range=span, has_events=bool(ev)))
    else:
        rec = rr.RecordingStream(application_id(result), recording_id=recording_id)
        rec.send_recording_name(recording_name(result, metadata))
        series = series_for(result, speed_limit_rev_per_s)
        layout = blueprint(series, result, scale_bar=scale, model=model,
                           rated_torque_Nm=rated_torque_Nm, stride=stride, time_range=span,
                           has_events=bool(ev))
        if sink is None:
            rec.save(str(path), default_blueprint=layout)
        else:
            sink(rec, layout)
    meta: dict[str, Any] = {"package_version": twin.__version__,
                            "series_hz": series_hz, "scene_hz": scene_hz}
    _flatten("", metadata, meta)
    rec.log("meta", rr.AnyValues(**meta), static=True)
    if len(result) > 0:
        t = result.t[::stride]
        idx = [rr.TimeColumn("sim_time", duration=t)]
        if first == 0:
            _series_styles(rec, series)
        _send_series(rec, result, series, stride, first)
        if rated_torque_Nm is not None:
            rec.log("signals/motor/torque_rated", rr.SeriesLines(names=["rated"],
                                                                 colors=[[150, 150, 150]]),
                    static=True)
            rec.send_columns("signals/motor/torque_rated", indexes=[idx[0]],
                             columns=rr.Scalars.columns(scalars=np.full(len(t),
                                                                        rated_torque_Nm)))
        s3 = stride_for(result, scene_hz)
        _log_scene(rec, model, result, s3, result.t[::s3], mechanism, scale)
    if ev:
        rec.send_columns("events", indexes=[rr.TimeColumn("sim_time",
                                                          duration=[e[0] for e in ev])],
                         columns=rr.TextLog.columns(text=[e[2] for e in ev],
                                                    level=[e[1] for e in ev]))
    rec.flush()
    rec.disconnect()
    return path


def _series_styles(rec: rr.RecordingStream, series: dict[str, list[tuple[str, str, float]]]
                   ) -> None:
    for ent, items in series.items():           # MinMax: a switching signal stays visible
        rec.log(ent, rr.SeriesLines(names=[it[0] for it in items], colors=series_colors(items),
                                    aggregation_policy="MinMax"), static=True)


def _send_series(rec: rr.RecordingStream, result: Result,
                 series: dict[str, list[tuple[str, str, float]]], stride: int, first: int
                 ) -> None:
    """The series' samples from result row ``first`` on (every ``stride``-th row)."""
    rows = np.arange(-(-first // stride) * stride, len(result), stride)
    if rows.size == 0:
        return
    idx = [rr.TimeColumn("sim_time", duration=result.t[rows])]
    for ent, items in series.items():
        cols = np.column_stack([_values(result, ch)[rows] * f for _, ch, f in items])
        rec.send_columns(ent, indexes=idx, columns=rr.Scalars.columns(
            scalars=cols if cols.shape[1] > 1 else cols[:, 0]))


class LiveStream:
    """Sends a run's series to a viewer while it simulates: the runner's ``observer``, called
    with the rows so far (it only reads them); :func:`write` with ``stream=`` finishes it (the
    rest of the series, the scene, the events, the final layout)."""

    def __init__(self, metadata: dict[str, Any], model: mujoco.MjModel, *, spawn: bool,
                 connect: str | None, series_hz: float = 1000.0,
                 speed_limit_rev_per_s: float | None = None) -> None:
        self.metadata, self.model = metadata, model
        self.spawn, self.connect = spawn, connect
        self.series_hz, self.speed_limit = series_hz, speed_limit_rev_per_s
        self.rec: rr.RecordingStream | None = None
        self.series: dict[str, list[tuple[str, str, float]]] = {}
        self.sent = 0

    def __call__(self, partial: Result) -> None:
        if len(partial) < 2:
            return
        if self.rec is None:
            self.rec = rr.RecordingStream(application_id(partial))
            self.rec.send_recording_name(recording_name(partial, self.metadata))
            self.series = series_for(partial, self.speed_limit)
            live_sink(self.spawn, self.connect)(self.rec, blueprint(
                self.series, partial, model=self.model, place_legends=False,
                time_range=run_time_range(partial, self.metadata)))
            _series_styles(self.rec, self.series)
        _send_series(self.rec, partial, self.series, stride_for(partial, self.series_hz),
                     self.sent)
        self.sent = len(partial)


def application_id(result: Result) -> str:
    """One application id per kind of recording layout (the viewer keeps one blueprint per
    id): the controller's name, and whether the run had a sensor model."""
    kind = str(result.meta.get("controller", "run")).replace("-", "_")
    sensed = "_sensed" if "x_meas" in result else ""
    return f"ddh_twin_run_{kind}{sensed}"


def recording_name(result: Result, metadata: dict[str, Any]) -> str:
    """What the viewer's recordings panel lists: scenario, fidelity, controller."""
    return " | ".join(str(v) for v in (metadata.get("scenario", "run"),
                                        metadata.get("fidelity", result.meta.get("fidelity")),
                                        result.meta.get("controller", "")) if v)


def write_scenario_run(path: str | Path, result: Result, scn: Any, *, series_hz: float = 1000.0,
                       scene_hz: float = 50.0, diverged: str | None = None,
                       diverged_at_s: float | None = None, sink: Any = None,
                       stream: LiveStream | None = None) -> Path:
    """The one way a scenario's run (or a diverged run's partial result) becomes a recording:
    the shipped MJCF, the scenario's metadata, the drive's limits and rated torque in ``full``
    fidelity (the ideal motor of ``paper`` fidelity has none), the eq. 31 report."""
    from twin.plant import model_path
    full = scn.fidelity == "full"
    motor = scn.plant.motor
    boom = scn.plant.mechanism.model == "boom"
    return write(path, result,
                 model=mujoco.MjModel.from_xml_path(str(model_path("boom.xml" if boom
                                                                   else "ddh.xml"))),
                 mechanism=scn.plant.mechanism,
                 metadata=scenario_metadata(scn), series_hz=series_hz, scene_hz=scene_hz,
                 torque_limit_Nm=motor.torque_limit_Nm if full else None,
                 speed_limit_rev_per_s=motor.speed_limit_rev_per_s if full else None,
                 rated_torque_Nm=motor.rated_torque_Nm if full else None,
                 stability=result.meta.get("stability"), diverged=diverged,
                 diverged_at_s=diverged_at_s, sink=sink, stream=stream)


def scenario_model(scn: Any) -> mujoco.MjModel:
    """The shipped MJCF a scenario's plant uses (for its scene)."""
    from twin.plant import model_path
    boom = scn.plant.mechanism.model == "boom"
    return mujoco.MjModel.from_xml_path(str(model_path("boom.xml" if boom else "ddh.xml")))


def live_stream(scn: Any, spawn: bool, connect: str | None, series_hz: float) -> LiveStream:
    """A :class:`LiveStream` set up for a scenario's run (its metadata, model, drive limit)."""
    full = scn.fidelity == "full"
    return LiveStream(scenario_metadata(scn), scenario_model(scn), spawn=spawn,
                      connect=connect, series_hz=series_hz,
                      speed_limit_rev_per_s=scn.plant.motor.speed_limit_rev_per_s if full
                      else None)


def live_sink(spawn: bool, connect: str | None) -> Any:
    """A ``sink`` for :func:`write` that sends the recording to a viewer instead of a file:
    a new one (``spawn``) or the one at ``connect`` (a rerun+http:// gRPC URL)."""
    def sink(rec: rr.RecordingStream, layout: rrb.Blueprint) -> None:
        if spawn:
            rec.spawn(default_blueprint=layout)
        else:
            rec.connect_grpc(connect, default_blueprint=layout)
    return sink


def scenario_metadata(scn: Any) -> dict[str, Any]:
    """Static metadata of a scenario run: names, fidelity, controller settings, parameters."""
    return {"scenario": scn.name, "description": scn.description, "fidelity": scn.fidelity,
            "dt_s": scn.dt_s, "duration_s": scn.duration_s,
            "controller": scn.controller.resolve(scn.nominal).as_table(),
            "reference": scn.reference.as_table(), "load": scn.load.as_table(),
            "sensing": scn.sensing.as_table(), "perturb": dict(scn.perturb),
            "plant": asdict(scn.plant), "rated_torque_Nm": scn.plant.motor.rated_torque_Nm}


def controller_colour(kind: str) -> tuple[int, int, int]:
    """A controller kind's colour (its config's ``colour``)."""
    from twin.control import CONTROLLERS
    cfg = CONTROLLERS.get(kind)
    return cfg.colour if cfg is not None else (120, 200, 120)


def write_figure(path: str | Path, figure: int, cases: Sequence[str],
                 traces: dict[tuple[str, str], dict[str, np.ndarray]], *, fidelity: str,
                 controllers: Sequence[str] = ("absmc", "pid", "p-ff", "pi-ad")) -> Path:
    """One paper figure as a recording: per case, (a) position with y_d and every controller
    [mm], (b) each controller's tracking error on its own axis, in um where it stays below
    1 mm after the first second, mm otherwise; one sim_time timeline. Legends and y ranges
    as in a run's layout (:func:`legend_layout`), for a plot of this layout's size."""
    path = Path(path)
    views: list[rrb.Vertical] = []
    rec = rr.RecordingStream(f"ddh_twin_fig{figure}", recording_id=f"fig{figure}-{fidelity}")
    rec.send_recording_name(f"Fig. {figure} ({fidelity} fidelity)")
    n_rows = 2 + len(controllers)                    # the position panel takes two rows
    width = WINDOW_PT[0] / max(len(cases), 1) - 40.0
    row = (WINDOW_PT[1] - 60.0) / n_rows
    for case in cases:
        label = case.split("-")[-1].upper() if case.endswith(("f1", "f2")) else "no load"
        base = f"fig{figure}/{label.replace(' ', '_')}"
        error_panels: list[dict[str, Any]] = []
        t_pos: np.ndarray | None = None
        pos_cols: list[np.ndarray] = []
        pos_names: list[str] = []
        for ctl in controllers:
            tr = traces.get((case, ctl))
            if tr is None:
                continue
            t = np.asarray(tr["t"])
            div = tr.get("diverged_at_s")
            note = "" if div is None else f", diverged at {float(div):.3g} s"
            idx = [rr.TimeColumn("sim_time", duration=t)]
            x_mm = np.asarray(tr["x"]) * MM
            rec.send_columns(f"{base}/position/{ctl}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=x_mm))
            e = np.asarray(tr["e"])
            late = np.abs(e[t >= 1.0])
            um = late.size > 0 and float(np.nanmax(late)) < 1e-3    # um where it is um
            unit, factor = ("um", 1e6) if um else ("mm", MM)
            rec.send_columns(f"{base}/error/{ctl}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=e * factor))
            color = [controller_colour(ctl)]
            rec.log(f"{base}/position/{ctl}", rr.SeriesLines(names=[ctl.upper() + note],
                                                             colors=color,
                                                             aggregation_policy="MinMax"),
                    static=True)
            rec.log(f"{base}/error/{ctl}", rr.SeriesLines(names=[f"e, {ctl.upper()} [{unit}]"],
                                                          colors=color,
                                                          aggregation_policy="MinMax"),
                    static=True)
            error_panels.append({"name": f"{label}: error, {ctl.upper()} [{unit}]{note}",
                                 "origin": f"/{base}/error/{ctl}",
                                 **_legend(t, [e * factor], [], (width, row - 45.0))})
            if t_pos is None:
                t_pos = t
                rec.send_columns(f"{base}/position/y_d", indexes=idx,
                                 columns=rr.Scalars.columns(scalars=np.asarray(tr["y_d"]) * MM))
                rec.log(f"{base}/position/y_d", rr.SeriesLines(names=["y_d"],
                                                               colors=[[200, 200, 200]]),
                        static=True)
                pos_cols.append(np.asarray(tr["y_d"]) * MM)
                pos_names.append("y_d")
            if len(t) > len(t_pos):
                t_pos = t
            pos_cols.append(x_mm)
            pos_names.append(ctl.upper() + note)
        time_axis = None
        if t_pos is not None:         # a diverged run's rows are a prefix: pad them with NaN
            pos_cols = [np.concatenate([c, np.full(len(t_pos) - len(c), np.nan)])
                        for c in pos_cols]
            time_axis = whole_time(float(t_pos[0]), float(t_pos[-1]))
        position = rrb.TimeSeriesView(name=f"Fig. {figure}, {label}: position [mm]",
                                      origin=f"/{base}/position", axis_x=time_axis,
                                      **_legend(t_pos, pos_cols, pos_names,
                                                (width, 2 * row - 45.0)))
        errors = [rrb.TimeSeriesView(axis_x=time_axis, **kw) for kw in error_panels]
        views.append(rrb.Vertical(position, *errors, row_shares=[2] + [1] * len(errors)))
    rec.save(str(path), default_blueprint=rrb.Blueprint(
        rrb.Horizontal(*views),
        rrb.TimePanel(timeline="sim_time", play_state="paused", state="collapsed"),
        collapse_panels=True))
    rec.log("meta", rr.AnyValues(figure=figure, fidelity=fidelity, cases=", ".join(cases),
                                 package_version=twin.__version__), static=True)
    rec.flush()
    rec.disconnect()
    return path
