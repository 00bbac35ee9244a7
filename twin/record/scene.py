"""The 3D scene of a run: the MJCF's geoms, every body's pose from the recorded slide position
(the boom's joints closed around it by twin.physics.boom, its payload placed by the events the
result says happened), the oil columns coloured by pressure, the load arrow, the turning rotor."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
import rerun as rr

from twin.record.series import BAR, PRESSURE_SCALE_BAR, pressure_colors
from twin.simulation.runner import Result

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
        rec.log(path, rr.Transform3D(translation=model.geom_pos[g], quaternion=rr.Quaternion(
            xyzw=_quat_xyzw(model.geom_quat[g]))), prim, static=True)     # one call per geom


def _body_poses(model: mujoco.MjModel, *xs: np.ndarray
                ) -> list[dict[str, tuple[np.ndarray, list[Any]]]]:
    """World pose of every body as a function of the slide position x (it is affine in x), for
    each of the position series ``xs`` (one kinematics pass pair for all of them)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    p0 = data.xpos.copy()
    q0 = data.xquat.copy()
    data.qpos[int(model.joint("slide").qposadr[0])] = 1.0
    mujoco.mj_kinematics(model, data)
    axis = data.xpos - p0
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)]
    return [{names[b]: (p0[b][None, :] + x[:, None] * axis[b][None, :], _quat_xyzw(q0[b]))
             for b in range(1, model.nbody)} for x in xs]


def _mechanism_poses(model: mujoco.MjModel, xs: np.ndarray, ts: np.ndarray,
                     result: Result) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World pose of every body at every frame for a linkage (model/boom.xml): the joints
    closed around the slide position x (twin.physics.boom.set_pose), the payload where the result
    says it was (``meta["mechanism"]`` and the events the runner carried out): on its stand
    (twin.physics.boom.park_payload) until it was picked up, on the hook
    (twin.physics.boom.hang_payload) until
    it was set down, then where it was set down."""
    from twin.physics.boom import BoomGeometry, hang_payload, park_payload, set_pose
    geometry = BoomGeometry.of(model)
    data = mujoco.MjData(model)
    info = result.meta.get("mechanism") or {}
    has_payload = (int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "payload")) >= 0
                   and info.get("payload_kg", 0.0) > 0.0)
    done = {e["kind"]: float(e["t_s"]) for e in result.meta.get("events", ())}
    attach = 0.0 if info.get("attached_at_start", True) else done.get("attach", math.inf)
    release = done.get("release", math.inf)
    if has_payload:
        adr = int(model.joint("payload").qposadr[0])
        park_payload(model, data, geometry, float(info.get("pick_angle_deg", 0.0)))
        parked = data.qpos[adr:adr + 7].copy()
    n = len(xs)
    pos = np.zeros((model.nbody, n, 3))
    quat = np.zeros((model.nbody, n, 4))
    for i in range(n):
        set_pose(model, data, geometry, float(xs[i]))
        mujoco.mj_kinematics(model, data)
        if has_payload:
            if attach <= ts[i] < release:
                hang_payload(model, data)
            elif not (ts[i] >= release and i > 0):   # set down: stays where it was put
                data.qpos[adr:adr + 7] = parked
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


def log_scene(rec: rr.RecordingStream, model: mujoco.MjModel, result: Result, stride: int,
               idx_t: np.ndarray,
               scale: tuple[float, float] = PRESSURE_SCALE_BAR) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    _log_geoms(rec, model)
    x = result["x"][::stride]
    idx = [rr.TimeColumn("sim_time", duration=idx_t)]
    if int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "boom")) >= 0:
        # a linkage: bodies turn as well as move; the oil columns are drawn in the barrel
        for body, (b_pos, b_quat) in _mechanism_poses(model, x, idx_t, result).items():
            rec.send_columns(f"world/{body}", indexes=idx, columns=rr.Transform3D.columns(
                translation=b_pos, quaternion=b_quat))
        _log_oil(rec, model, result, stride, idx, x, scale)
        return
    poses, ghost = _body_poses(model, x, result["y_d"][::stride] if "y_d" in result else x[:0])
    for body, (pos, quat) in poses.items():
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
        pos_d = ghost["load"][0]
        half = model.geom("load_block").size
        rec.log("world/y_d_ghost", rr.Boxes3D(half_sizes=[half * 1.02], colors=[[200, 200, 200,
                                                                                 60]],
                                              fill_mode="solid"), static=True)
        rec.send_columns("world/y_d_ghost", indexes=idx,
                         columns=rr.Transform3D.columns(translation=pos_d))
    # load force arrow at the load block, against extension for F > 0
    load_pos = poses["load"][0]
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
        rec.log(path, rr.Transform3D(quaternion=rr.Quaternion(xyzw=_Z_TO_X)),
                rr.Cylinders3D.from_fields(radii=[0.98 * radius], fill_mode="solid"), static=True)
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


