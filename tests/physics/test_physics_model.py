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


def _model(path: Path) -> mujoco.MjModel:
    """A plant's model of an MJCF file (physics_model.lease), its own copy."""
    return physics_model.lease(path)[1]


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
    lean = _model(path)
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
    a, b = _model(path), _model(path)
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
    a = _model(mine)
    assert len(physics_model._CACHE) == before + 1
    b = _model(alias)
    assert len(physics_model._CACHE) == before + 1 and b is not a
    assert a.jnt_range[0, 1] == b.jnt_range[0, 1] == 0.4
    mine.write_text(text.replace('range="0 0.4"', 'range="0 0.35"'))
    assert _model(alias).jnt_range[0, 1] == 0.35
    mine.unlink()
    with pytest.raises(ConfigError, match=r"^mjcf: cannot load .*alias\.xml: No such file"):
        _model(alias)


def _arrays(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every array of a model, and its options, as copies."""
    out = {name: np.array(getattr(m, name)) for name in dir(m)
           if not name.startswith("_") and isinstance(getattr(m, name), np.ndarray)}
    out.update({f"opt.{name}": np.array(getattr(m.opt, name)) for name in dir(m.opt)
                if not name.startswith("_") and isinstance(getattr(m.opt, name),
                                                           (float, int, np.ndarray))})
    return out


def test_a_leased_model_is_the_compiled_model_again(monkeypatch: pytest.MonkeyPatch) -> None:
    """A pair handed back is the next lease's: the same objects, the model the compiled one
    again in every array and option however it was written (mj_copyModel into it)."""
    monkeypatch.setattr(physics_model, "_FREE", {})
    path = physics_model.model_path("boom.xml")
    pristine = _arrays(_model(path))
    key, model, data = physics_model.lease(path)
    assert data is None
    data = mujoco.MjData(model)
    written = 0
    for name, value in _arrays(model).items():
        if name.startswith("opt.") or value.dtype.kind != "f" or not value.size:
            continue
        getattr(model, name)[...] += 1.5
        written += 1
    model.opt.timestep, model.opt.disableflags = 0.123, 7
    assert written > 50
    physics_model.give_back(key, model, data)
    key2, again, data2 = physics_model.lease(path)
    assert key2 == key and again is model and data2 is data
    now = _arrays(again)
    assert now.keys() == pristine.keys()
    for name, value in pristine.items():
        assert np.array_equal(now[name], value, equal_nan=True), name
    assert physics_model.lease(path)[2] is None                  # the pool is empty again


#: Short runs of every kind of plant: both fidelities (the second with seal friction and another
#: mass: the plant's conditional and scaling writes), the boom with its payload's welds, the
#: valve drive, the open circuit, the thermal twin.
_KINDS = [("simple-sine-f1", {}),
          ("simple-sine-f1", {"fidelity": "full", "plant.cylinder.coulomb_friction_N": 200.0,
                              "plant.cylinder.breakaway_friction_N": 300.0,
                              "plant.cylinder.mass_kg": 150.0}),
          ("boom-pick", {"controller.kind": "pi-ad", "plant.mechanism.attach_s": 0.1,
                        "plant.mechanism.release_s": 0.2}),
          ("valve-simple-sine-f1", {}), ("open-circuit-p", {}), ("duty-cycle-hour", {})]


def _runs(order: list[int]) -> dict[int, tuple[np.ndarray, dict[str, float]]]:
    out = {}
    for i in order:
        name, changes = _KINDS[i]
        scn = scenario.with_changes(scenario.load(name), {"duration_s": 0.3, **changes})
        result, metrics = assembly.execute(scn)
        out[i] = (result.data, metrics)
    return out


def test_runs_on_handed_back_pairs_are_those_on_fresh_ones(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    """A run's plant takes the model and data an earlier run of its file handed back: every
    recorded channel and metric is bit for bit that of a run on a new copy and a new MjData,
    whatever ran before on the pair; and a result stays as it was while later runs reuse the
    pair it ran on."""
    monkeypatch.setattr(physics_model, "_FREE_MAX", 0)
    monkeypatch.setattr(physics_model, "_FREE", {})
    fresh = _runs(list(range(len(_KINDS))))
    monkeypatch.setattr(physics_model, "_FREE_MAX", 4)
    order = [0, 1, 2, 3, 4, 5, 5, 4, 3, 2, 1, 0, 2, 0]
    first = _runs(order[:6])
    kept = {i: d.copy() for i, (d, _) in first.items()}
    again = _runs(order[6:])
    assert sum(len(v) for v in physics_model._FREE.values()) >= 2      # pairs were reused
    for i, (data, metrics) in fresh.items():
        for runs in (first, again):
            assert np.array_equal(runs[i][0], data, equal_nan=True), _KINDS[i]
            assert runs[i][1].keys() == metrics.keys()
            assert all(np.array_equal(runs[i][1][k], v, equal_nan=True)
                       for k, v in metrics.items()), _KINDS[i]
        assert np.array_equal(first[i][0], kept[i], equal_nan=True), _KINDS[i]


def test_a_released_plant_holds_no_model_or_data() -> None:
    scn = scenario.load("simple-sine-f1")
    p = plant.Plant(scn.true_plant, None, scn.dt_s)
    p.release()
    assert not hasattr(p, "data") and not hasattr(p, "model")
    with pytest.raises(AttributeError):
        p.hot_args()
