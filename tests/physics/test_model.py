"""Test 1 of the plant issue: the MJCF loads, every element is named, 1 s of stepping is clean."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from twin.physics.params import Cylinder, PlantParams
from twin.physics.physics_model import model_path
from twin.physics.plant import Plant

OBJECTS = [
    (mujoco.mjtObj.mjOBJ_BODY, "nbody"), (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
    (mujoco.mjtObj.mjOBJ_GEOM, "ngeom"), (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
    (mujoco.mjtObj.mjOBJ_SENSOR, "nsensor"), (mujoco.mjtObj.mjOBJ_MATERIAL, "nmat"),
    (mujoco.mjtObj.mjOBJ_LIGHT, "nlight"), (mujoco.mjtObj.mjOBJ_CAMERA, "ncam"),
    (mujoco.mjtObj.mjOBJ_KEY, "nkey"), (mujoco.mjtObj.mjOBJ_TEXTURE, "ntex"),
]


@pytest.mark.parametrize("name", ["ddh.xml", "scene.xml"])
def test_every_element_is_named(name: str) -> None:
    m = mujoco.MjModel.from_xml_path(str(model_path(name)))
    for obj, count in OBJECTS:
        for i in range(getattr(m, count)):
            if obj == mujoco.mjtObj.mjOBJ_BODY and i == 0:
                continue  # the world body is implicit
            assert mujoco.mj_id2name(m, obj, i), f"{name}: unnamed {obj.name} #{i}"


def test_model_matches_the_parameters() -> None:
    p = Plant(PlantParams(cylinder=Cylinder(mass_kg=150.0, stroke_m=0.5, damping_N_s_per_m=80.0)))
    m = p.model
    assert p.moving_mass_kg == pytest.approx(150.0, rel=1e-12)
    assert m.body_subtreemass[m.body("piston").id] == pytest.approx(150.0, rel=1e-12)
    assert tuple(m.jnt_range[m.joint("slide").id]) == (0.0, 0.5)
    assert m.dof_damping[0] == 80.0
    assert m.opt.timestep == 1e-4
    default = Plant()
    assert default.moving_mass_kg == pytest.approx(100.0, rel=1e-12)


def test_one_second_of_stepping_raises_no_warning() -> None:
    m = mujoco.MjModel.from_xml_path(str(model_path("scene.xml")))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    d.ctrl[m.actuator("hydraulic_force").id] = 2000.0     # drives the piston into the end stop
    d.ctrl[m.actuator("load_force").id] = 500.0
    for _ in range(round(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    assert all(int(w.number) == 0 for w in d.warning)
    # net force 1500 N pushes the piston onto the far stop; it holds there within 0.1 mm
    assert abs(d.sensor("position").data[0] - 0.4) < 1e-4
    # the limit sensor reports the magnitude of the constraint force
    assert d.sensor("end_stop_force").data[0] == pytest.approx(1500.0, rel=1e-3)
    assert d.qfrc_constraint[0] == pytest.approx(-1500.0, rel=1e-3)
    assert np.isfinite(d.qpos).all()
