"""``fidelity`` is a preset (issue 30): it sets the plant fields that say "auto" once, where a
scenario is read (twin.physics.params.with_fidelity); the circuit and the drive are built from
the parameters alone, and a field given explicitly overrides the preset."""

from __future__ import annotations

from dataclasses import replace

import pytest

from twin import scenario
from twin.core.errors import ConfigError
from twin.physics import hydraulics, motor
from twin.physics.params import FIDELITY_PRESETS, PlantParams, preset_of, with_fidelity
from twin.physics.plant import Plant


@pytest.mark.parametrize("fidelity", sorted(FIDELITY_PRESETS))
def test_a_preset_resolves_every_auto_field(fidelity: str) -> None:
    p = with_fidelity(PlantParams(), fidelity)
    for (sec, name), value in FIDELITY_PRESETS[fidelity].items():
        assert getattr(getattr(p, sec), name) == value
    assert preset_of(p) == fidelity
    assert with_fidelity(p, fidelity) is p and with_fidelity(p, "paper") is p  # resolved
    assert Plant(p, None).circuit == Plant(PlantParams(), fidelity).circuit
    assert Plant(p, None).drive == Plant(PlantParams(), fidelity).drive


def test_what_each_preset_means_for_the_circuit_and_the_drive() -> None:
    paper = hydraulics.circuit(with_fidelity(PlantParams(), "paper"))
    full = hydraulics.circuit(with_fidelity(PlantParams(), "full"))
    assert (paper.k_check, paper.k_relief, paper.acc_dynamic) == (0.0, 0.0, False)
    assert paper.e_a == PlantParams().pumps.efficiency_a and paper.c_pump_a == 0.0
    assert full.k_check > 0.0 and full.acc_dynamic and full.e_a == 1.0 and full.c_pump_a > 0.0
    assert motor.drive(with_fidelity(PlantParams(), "paper")).ideal
    assert not motor.drive(with_fidelity(PlantParams(), "full")).ideal


def test_an_explicit_field_overrides_the_preset() -> None:
    scn = scenario.load("simple-sine", ["plant.circuit.valves=on", "plant.motor.drive=pi"])
    assert scn.fidelity == "paper" and preset_of(scn.true_plant) == "custom"
    c = hydraulics.circuit(scn.true_plant)
    assert c.k_check > 0.0 and not c.acc_dynamic                 # valves on, gas still fixed
    assert not motor.drive(scn.true_plant).ideal
    full = scenario.with_changes(scn, {"fidelity": "full"})     # the rest follows the preset
    assert hydraulics.circuit(full.true_plant).acc_dynamic
    assert scenario.write(scn).count('valves = "on"') == 1


def test_an_unresolved_plant_is_refused_in_one_line() -> None:
    with pytest.raises(ConfigError, match=r"^plant: a field says 'auto'; allowed: "):
        Plant(PlantParams(), None)
    with pytest.raises(ConfigError, match=r"^motor\.drive: 'auto'; allowed: "):
        motor.drive(replace(with_fidelity(PlantParams(), "paper"),
                            motor=PlantParams().motor))
