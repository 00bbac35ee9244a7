"""The model the physics runs on: the shipped MJCF with what the run never reads taken out.

The MJCF stays the one source (the recorder and the pictures show it whole); the plant compiles
from it, through ``mujoco.MjSpec``, a physics-only copy:

* the purely visual geoms go (``MjSpec.discard_visual``: geoms that cannot collide and are not
  referenced, with the materials and textures; body inertia never comes from them here, as
  every moving body states its inertial or its geoms' density is 0);
* bodies without a joint are fused into their parents (``compiler.fusestatic``: on model/ddh.xml
  the load block and the piston become one body of the same mass on the slide, the barrel
  part of the world; bodies an equality or a site refers to by name are kept);
* every sensor except the slide's ``jointlimitfrc`` (the end-stop force the step reads) goes, and
  so do cameras and lights.

Every joint, limit, equality, actuator, friction and mass property stays: :func:`check_same`
compares the compiled physics-only model with the full one on each of them (joint, dof and
equality arrays, the total mass of the bodies below each joint), and the tests run both models
side by side on both mechanisms (identical trajectories). Measured gain: docs/performance.md.
"""

from __future__ import annotations

import copy
import ctypes
import os
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from twin.core import jit
from twin.core.errors import ConfigError

if TYPE_CHECKING:
    from twin.physics.params import PlantParams

#: Where the shipped MJCF files are, looked up once (importlib.resources: ~0.1 ms a call).
_MODEL_FOLDER = Path(str(resources.files("twin.model")))


def model_path(name: str = "ddh.xml") -> Path:
    """Path of a shipped MJCF file (``model/`` in the source tree, ``twin.model`` installed)."""
    p = _FOUND.get(name) or _MODEL_FOLDER / name
    if name not in _FOUND and not p.is_file():
        raise ConfigError(f"model: {name} not found in the package (looked at {p})")
    _FOUND[name] = p
    return p


_FOUND: dict[str, Path] = {}        # the shipped MJCF files found so far, by name


def shipped_model(params: PlantParams) -> Path:
    """The shipped MJCF of a plant's mechanism (``mechanism.model``): model/ddh.xml, the slide,
    or model/boom.xml."""
    return model_path("boom.xml" if params.mechanism.model == "boom" else "ddh.xml")


#: The model arrays that must be equal between the full and the physics-only model.
SAME = ("jnt_type", "jnt_range", "jnt_stiffness", "jnt_limited", "dof_damping",
        "dof_frictionloss", "dof_armature", "eq_type", "eq_data", "eq_solref", "eq_solimp",
        "actuator_gear", "opt.timestep", "opt.gravity")


Key = tuple[int, int, int, int, bool]          # a file (device, inode, mtime, size), lean?
_CACHE: dict[Key, mujoco.MjModel] = {}


def _compiled(path: str | Path, physics_only: bool) -> tuple[Key, mujoco.MjModel]:
    """The file's key and its compiled model (compiled once per file and version; the
    physics-only one checked against the full one the first time). Never written to."""
    p = Path(path)
    try:                            # the file itself, however it is named, as last changed
        st = os.stat(p)
    except OSError as err:
        raise ConfigError(f"mjcf: cannot load {path}: {err.strerror}") from None
    key = (st.st_dev, st.st_ino, st.st_mtime_ns, st.st_size, physics_only)
    if key not in _CACHE:
        try:
            full = mujoco.MjModel.from_xml_path(str(p))
            if physics_only:
                phys = _physics_only(p)
                check_same(full, phys)
                full = phys
        except ValueError as err:
            raise ConfigError(f"mjcf: cannot load {path}: {str(err).splitlines()[0]}") from None
        _CACHE[key] = full
    return key, _CACHE[key]


#: Model copies and their data handed back by finished runs (:func:`give_back`), by file: a
#: new plant of the same file takes one instead of making both (0.5-0.6 ms of its set-up).
_FREE: dict[Key, list[tuple[mujoco.MjModel, mujoco.MjData]]] = {}
_FREE_MAX = 4                       # kept per file (a sweep's threads each hold one at most)
_copy_model = ctypes.CDLL(str(jit.MUJOCO_LIBRARY)).mj_copyModel
_copy_model.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
_copy_model.restype = ctypes.c_void_p


def lease(path: str | Path, physics_only: bool = True
          ) -> tuple[Key, mujoco.MjModel, mujoco.MjData | None]:
    """(key, model, data) for a new plant of an MJCF file, the model its own to write its
    parameters into: a pair an earlier run handed back, its model made the compiled model
    again in every field (MuJoCo's ``mj_copyModel`` into it: the struct and the whole buffer,
    the buffer kept where it is) and its data to be reset by the plant (``mj_resetData``
    clears the whole buffer, as a new ``MjData`` is made); else a fresh copy of the compiled
    model and None (the plant makes its data). Bit for bit the same runs either way
    (tests/physics/test_physics_model.py)."""
    key, compiled = _compiled(path, physics_only)
    try:
        model, data = _FREE[key].pop()          # (atomic: a sweep's threads share the pool)
    except (KeyError, IndexError):
        return key, copy.copy(compiled), None
    _copy_model(model._address, compiled._address)
    return key, model, data


def give_back(key: Key, model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Hand a finished plant's model and data to the next :func:`lease` of its file. Only
    for a pair nothing else refers to any more (twin.physics.plant.Plant.release)."""
    free = _FREE.setdefault(key, [])
    if len(free) < _FREE_MAX:
        free.append((model, data))


def _physics_only(path: str | Path) -> mujoco.MjModel:
    """The physics-only model of an MJCF file (module doc), uncached."""
    spec = mujoco.MjSpec.from_file(str(path))
    spec.discard_visual()
    spec.compiler.fusestatic = True
    for sensor in list(spec.sensors):
        if not (sensor.type == mujoco.mjtSensor.mjSENS_JOINTLIMITFRC
                and sensor.objname == "slide"):
            spec.delete(sensor)
    for element in [*spec.cameras, *spec.lights]:
        spec.delete(element)
    return spec.compile()


def _get(m: mujoco.MjModel, name: str) -> np.ndarray:
    obj: object = m
    for part in name.split("."):
        obj = getattr(obj, part)
    return np.asarray(obj)


def moved_bodies(m: mujoco.MjModel, joint: int) -> list[int]:
    """The bodies a joint moves: its body and every body below it."""
    top = int(m.jnt_bodyid[joint])
    out = []
    for i in range(m.nbody):
        b = i
        while b > 0 and b != top:
            b = int(m.body_parentid[b])
        if b == top:
            out.append(i)
    return out


def moving_mass_kg(m: mujoco.MjModel, joint: int) -> float:
    """The mass of the bodies the joint moves."""
    return float(sum(float(m.body_mass[i]) for i in moved_bodies(m, joint)))


def check_same(full: mujoco.MjModel, phys: mujoco.MjModel) -> None:
    """Refuse a physics-only model that differs from the full one in what the physics uses."""
    for name in SAME:
        if not np.array_equal(_get(full, name), _get(phys, name)):
            raise ConfigError(f"mjcf: the physics-only model changed {name}; allowed: a model "
                              "whose visual elements carry no physics")
    for j in range(full.njnt):
        if moving_mass_kg(full, j) != moving_mass_kg(phys, j):
            raise ConfigError(f"mjcf: the physics-only model changed the mass on joint {j}")
