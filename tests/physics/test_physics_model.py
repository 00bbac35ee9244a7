"""The physics-only model (twin/physics/physics_model.py): derived from the shipped MJCF, it keeps
every joint, limit, equality and mass the physics uses, and the runs on it are bit-identical to
the runs on the file as written, on both mechanisms and in both fidelities."""

from __future__ import annotations

import copy
import functools
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twin import scenario
from twin.core.errors import ConfigError
from twin.physics import physics_model, plant
from twin.scenario import assembly


def _run(name: str, fidelity: str, physics_only: bool, monkeypatch: pytest.MonkeyPatch
         ) -> np.ndarray:
    monkeypatch.setattr(plant, "Plant", functools.partial(plant.Plant, physics_only=physics_only))
    scn = scenario.with_changes(scenario.load(name), {
        "fidelity": fidelity, "controller.kind": "pi-ad", "duration_s": 3.0 if name == "boom-pick"
        else 1.0, **({"plant.mechanism.attach_s": 1.0, "plant.mechanism.release_s": 2.0}
                     if name == "boom-pick" else {})})
    result, _ = assembly.execute(scn)
    return result.data


@pytest.mark.parametrize("name", ["simple-sine-f1", "boom-pick"])
@pytest.mark.parametrize("fidelity", ["paper", "full"])
def test_runs_on_the_physics_only_model_are_identical(name: str, fidelity: str,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    """Every recorded channel of every step, bit for bit (the boom picks up and releases its
    payload within the run: both welds and the linkage act)."""
    whole = _run(name, fidelity, False, monkeypatch)
    lean = _run(name, fidelity, True, monkeypatch)
    assert whole.shape == lean.shape and np.isfinite(lean[:, 1]).all()
    assert np.array_equal(whole, lean, equal_nan=True)


@pytest.mark.parametrize("file", ["ddh.xml", "boom.xml"])
def test_what_the_physics_only_model_keeps_and_drops(file: str) -> None:
    path = physics_model.model_path(file)
    full = mujoco.MjModel.from_xml_path(str(path))
    lean = physics_model.load(path)
    assert full.ngeom > 0 and lean.ngeom == 0                  # every geom of both is visual
    assert lean.nsensor == 1 and full.nsensor >= 1             # the end-stop force alone
    assert lean.njnt == full.njnt and lean.neq == full.neq and lean.nu == full.nu
    assert lean.nbody < full.nbody                             # static bodies fused
    for j in range(full.njnt):
        assert physics_model.moving_mass_kg(lean, j) == physics_model.moving_mass_kg(full, j)
    if file == "ddh.xml":                                      # piston + load: one 100 kg body
        assert lean.nbody == 2 and lean.body_mass[1] == 5.0 + 95.0
    else:
        assert {lean.site(i).name for i in range(lean.nsite)} >= {"rod_end", "rod_pin", "hook"}


def test_each_plant_gets_its_own_copy_and_a_changed_physics_is_refused() -> None:
    path = physics_model.model_path()
    a, b = physics_model.load(path), physics_model.load(path)
    a.dof_damping[0] = 123.0
    assert b.dof_damping[0] != 123.0
    full = mujoco.MjModel.from_xml_path(str(physics_model.model_path()))
    changed = copy.copy(full)
    changed.jnt_range[0, 1] = 0.3
    with pytest.raises(ConfigError, match=r"^mjcf: the physics-only model changed jnt_range"):
        physics_model.check_same(full, changed)
    changed = copy.copy(full)
    changed.body_mass[full.body("load").id] += 1.0
    with pytest.raises(ConfigError, match=r"^mjcf: the physics-only model changed the mass"):
        physics_model.check_same(full, changed)


def test_the_compiled_model_follows_its_file(tmp_path: Path) -> None:
    """A model is compiled once per file and version: the same file under another name is
    not compiled again, an edited file is (its new range read), a missing one is a ConfigError."""
    text = physics_model.model_path().read_text()
    mine = tmp_path / "mine.xml"
    mine.write_text(text)
    alias = tmp_path / "alias.xml"
    alias.symlink_to(mine)
    before = len(physics_model._CACHE)
    a = physics_model.load(mine)
    assert len(physics_model._CACHE) == before + 1
    b = physics_model.load(alias)
    assert len(physics_model._CACHE) == before + 1 and b is not a
    assert a.jnt_range[0, 1] == b.jnt_range[0, 1] == 0.4
    mine.write_text(text.replace('range="0 0.4"', 'range="0 0.35"'))
    assert physics_model.load(alias).jnt_range[0, 1] == 0.35
    mine.unlink()
    with pytest.raises(ConfigError, match=r"^mjcf: cannot load .*alias\.xml: No such file"):
        physics_model.load(alias)
