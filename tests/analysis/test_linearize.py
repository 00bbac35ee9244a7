"""The twin linearised as it runs (twin/analysis/linearize.py): the hydraulic natural frequency
against the analytic sqrt(beta A^2 / (V M)) form, and the linear model's frequency response against
a simulated frequency-response analysis of the nonlinear twin (ramped sine excitation, as a lab
does it) at 20 frequencies up to 0.95 of the resonance at three positions."""

from __future__ import annotations

import math
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from twin.analysis import fra, linearize
from twin.core.errors import ConfigError
from twin.physics.params import PlantParams
from twin.physics.plant import Plant

P = PlantParams()
#: The full circuit with pumps that do not leak and seals without dry friction: a rest point
#: that is an equilibrium with every valve shut (see the test below for the leaking pumps).
TIGHT = replace(P, cylinder=replace(P.cylinder, coulomb_friction_N=0.0, breakaway_friction_N=0.0),
                pumps=replace(P.pumps, leakage_from="coefficient"))
POSITIONS = (0.05, 0.2, 0.35)


@pytest.mark.parametrize(("fidelity", "params", "tol"), [
    ("paper", P, 7.5e-4),        # measured 2.5e-4
    ("full", TIGHT, 1e-2),       # measured 3.5e-3 (the motor's speed loop couples in)
])
def test_the_natural_frequency_is_the_analytic_one(fidelity: str, params: PlantParams,
                                                   tol: float) -> None:
    plant = Plant(params, fidelity)
    for x in POSITIONS:
        mode = linearize.hydraulic_mode(linearize.linearize(plant, x))
        want = linearize.analytic_natural_frequency_Hz(plant, x)
        assert mode.frequency_Hz == pytest.approx(want, rel=tol), x
        assert 0.0 < mode.damping < 0.1


@pytest.mark.parametrize(("fidelity", "params"), [("paper", P), ("full", TIGHT)])
def test_the_linear_model_agrees_with_a_simulated_frequency_analysis(
        fidelity: str, params: PlantParams) -> None:
    """Gain within 0.07 dB and phase within 0.7 deg at 20 log-spaced frequencies from 1 Hz to
    0.95 f_n at three positions (measured: paper 0.021 dB / 0.21 deg, full 0.013 dB /
    0.12 deg; the issue asks 0.5 dB / 3 deg)."""
    plant = Plant(params, fidelity)
    worst_db = worst_deg = 0.0
    for x in POSITIONS:
        lin = linearize.linearize(plant, x)
        f_n = linearize.hydraulic_mode(lin).frequency_Hz
        freqs = np.geomspace(1.0, 0.95 * f_n, 20)
        for f, h in zip(freqs, linearize.frequency_response(lin, freqs), strict=True):
            sim = fra.response(plant, x, float(f))
            worst_db = max(worst_db, abs(20.0 * math.log10(abs(sim) / abs(h))))
            worst_deg = max(worst_deg, abs(math.degrees(np.angle(sim / h))))
    assert worst_db < 0.07 and worst_deg < 0.7, (worst_db, worst_deg)


def test_low_frequencies_are_the_pumps_flow_into_the_piston_area() -> None:
    """Well below the resonance x/n is an integrator, -90 deg, of the velocity per speed the two
    chambers agree on when the force balance holds them (A_A dp_A = A_B dp_B):
    v/n = (A_A q_A/V_A + A_B q_B/V_B) / (A_A^2/V_A + A_B^2/V_B), q = D eta (paper fidelity)."""
    plant = Plant(P, "paper")
    lin = linearize.linearize(plant, 0.2)
    h = linearize.frequency_response(lin, [0.5])[0]
    cyl, pumps = P.cylinder, P.pumps
    va, vb, aa, ab = cyl.volume_a_m3(0.2), cyl.volume_b_m3(0.2), cyl.area_a_m2, cyl.area_b_m2
    v_per_n = ((aa * pumps.displacement_a_m3_per_rev * pumps.efficiency_a / va
                + ab * pumps.displacement_b_m3_per_rev * pumps.efficiency_b / vb)
               / (aa**2 / va + ab**2 / vb))
    want = v_per_n / (2.0 * math.pi * 0.5)
    assert abs(h) == pytest.approx(want, rel=1e-4)          # measured 3.1e-5 at 0.5 Hz
    assert math.degrees(np.angle(h)) == pytest.approx(-90.0, abs=0.1)   # -90.0096


def test_leaking_pumps_rest_on_an_open_check_valve_and_the_boom_linearises() -> None:
    """With the full circuit's leaking pumps the rest point needs the pumps turning, and the
    lower chamber drains until its check valve opens (a kink the report names); the boom's
    mechanism (nine degrees of freedom, the linkage closed) linearises with its slower mode."""
    plant = Plant(P, "full")
    lin = linearize.linearize(plant, 0.2)
    assert lin.point.valves_open == ("check valve A",) and lin.point.n_cmd != 0.0
    boom = Plant(replace(P, mechanism=replace(P.mechanism, model="boom")), "paper")
    lin = linearize.linearize(boom, 0.2)
    assert len(lin.states) == 20
    assert 5.0 < linearize.hydraulic_mode(lin).frequency_Hz < 50.0


def test_the_control_package_takes_the_model_and_bad_requests_are_refused() -> None:
    import control
    lin = linearize.linearize(Plant(P, "paper"), 0.2)
    sys = linearize.to_control(lin, "p_l")
    ours = linearize.frequency_response(lin, [10.0], "p_l")[0]
    theirs = complex(sys(np.exp(2j * math.pi * 10.0 * lin.dt)))
    assert abs(theirs - ours) < 1e-9 * abs(ours)
    assert isinstance(sys, control.StateSpace)
    with pytest.raises(ConfigError, match=r"^--at: x = 0\.4 m; allowed: off the end stops"):
        linearize.linearize(Plant(P, "paper"), 0.4)
    with pytest.raises(ConfigError, match=r"^output: got 'q'"):
        linearize.frequency_response(lin, [1.0], "q")
    r = run_cli("analyze", "frequency", "simple-sine", "--at", "x=0.2")
    assert r.returncode == 0 and "90.3" in r.stdout
    png = Path(tempfile.mkdtemp()) / "bode.png"
    r = run_cli("analyze", "frequency", "simple-sine", "--at", "0.2", "--controller", "p-ff",
                "--png", str(png))
    assert r.returncode == 0 and "gain margin" in r.stdout and png.stat().st_size > 20_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = run_cli("analyze", "frequency", "simple-sine", "--png", "/nonexistent/dir/b.png")
    assert r.returncode == 2 and "--png: cannot write" in r.stderr
    r = run_cli("analyze", "frequency", "simple-sine", "--at", "x=abc")
    assert r.returncode == 2 and r.stderr.strip().endswith("allowed: a position in m, e.g. x=0.2")


def test_the_design_pi_ad_keeps_its_6_dB_and_loses_it_on_the_full_circuit() -> None:
    """The shipped pi-ad gains were designed for a 6 dB gain margin on the linearised paper
    plant (twin/control/linear.py, mid-stroke): the loop of the twin's own linearisation gives
    2.005 there (within 1 %); on the full circuit the same gains leave the loop unstable at
    mid-stroke, as the runs that ride the drive's limits say (docs/results.md)."""
    from twin import scenario
    from twin.analysis import loop
    from twin.scenario import assembly
    scn = scenario.with_changes(scenario.load("simple-sine"), {"controller.kind": "pi-ad"})
    lp = loop.loop(Plant(P, "paper"), assembly.build_controller(scn), 0.2)
    assert lp.stable and lp.gain_margin == pytest.approx(2.0, rel=0.01)     # measured 2.005
    assert 40.0 < lp.phase_margin_deg < 70.0                   # measured 54.2
    full = scenario.with_changes(scn, {"fidelity": "full"})
    lp = loop.loop(Plant(full.true_plant, "full"), assembly.build_controller(full), 0.2)
    assert not lp.stable and lp.largest_pole > 1.001           # measured 1.0037
    with pytest.raises(ConfigError, match=r"^controller: got 'absmc'; allowed: a controller "
                                          r"with a linear form"):
        loop.loop(Plant(P, "paper"), assembly.build_controller(scenario.load("simple-sine")),
                  0.2)


def _oscillation_growth(scn) -> float:
    """A run's oscillation above ~50 Hz in 3.0-3.5 s over that in 0.1-0.6 s (its growth)."""
    from twin.scenario import assembly
    result, _ = assembly.execute(scn)
    e, t = result["e"], result.t
    band = e - np.convolve(e, np.ones(200) / 200, mode="same")
    return float(np.max(np.abs(band[(t > 3.0) & (t < 3.5)]))
                 / np.max(np.abs(band[(t > 0.1) & (t < 0.6)])))


def test_the_gain_margin_is_where_the_nonlinear_twin_starts_to_oscillate() -> None:
    """p-ff's gain margin at mid-stroke from the linear loop (2.05), checked on the nonlinear
    twin held at 200 mm and nudged by a 200 N load step: with Kp at 0.9 x the margin the
    oscillation at the hydraulic frequency decays over 3 s, at 1.1 x it grows (measured
    6.8 -> 5.9 um and 7.0 -> 8.2 um)."""
    from twin import scenario
    from twin.analysis import loop
    from twin.scenario import assembly
    base = scenario.with_changes(scenario.load("simple-sine"), {"controller.kind": "p-ff"})
    ctl = assembly.build_controller(base)
    gm = loop.loop(Plant(P, "paper"), ctl, 0.2).gain_margin
    assert 1.9 < gm < 2.2
    growth = {}
    for factor in (0.9, 1.1):
        scn = scenario.with_changes(base, {
            "controller.kp": ctl.kp * gm * factor, "reference.kind": "step",
            "reference.before_m": 0.2, "reference.after_m": 0.2, "reference.rise_time_s": 1.0,
            "load.kind": "step", "load.after_N": 200.0, "load.t0_s": 0.05, "duration_s": 3.6,
            "record_every": 1})
        growth[factor] = _oscillation_growth(scn)
    assert growth[0.9] < 0.95 and growth[1.1] > 1.05, growth


# -- the baselines' design procedures on this linearisation (twin.analysis.loop_design.TwinMargins)

def test_design_on_the_twin_is_the_analytic_design_on_the_paper_plant() -> None:
    """On the paper plant the twin's own linearisation (discrete, at dt) and the hand-derived
    continuous model give the same designs: p-ff Kp 128.03 vs 127.84 (0.15 %), pi-ad Kp
    0.08 %, K_L 1.8 % (measured; its optimum is flat)."""
    from twin.analysis.loop_design import TwinMargins
    from twin.control import design
    margins = TwinMargins(P, "paper")
    assert design.design_pff(P, margins)["kp"] == pytest.approx(
        design.design_pff(P)["kp"], rel=2e-3)
    twin_piad, analytic = design.design_piad(P, margins), design.design_piad(P)
    assert twin_piad["kp"] == pytest.approx(analytic["kp"], rel=2e-3)
    assert twin_piad["kpl"] == pytest.approx(analytic["kpl"], rel=5e-2)


def test_a_design_for_the_full_circuit_is_one_option_away() -> None:
    """The same procedure on the full circuit: a pi-ad whose loop keeps its 6 dB over the stroke
    (worst 2.033 measured) where the paper design's is unstable, and which tracks the loaded
    simple sine there 14x better, off the drive's limits (0.028 mm, 0.0065 % of the time at a
    limit, against 0.41 mm at its limit 57 % of the time, measured)."""
    from twin import scenario
    from twin.analysis.loop_design import TwinMargins, assembly_controller
    from twin.control import design
    from twin.scenario import assembly
    scn = scenario.load("simple-sine-f1", ("fidelity=full",), controller="pi-ad")
    margins = TwinMargins(scn.nominal_plant, "full")
    gains = {k: v for k, v in design.design_piad(scn.nominal_plant, margins).items()
             if k != "tau_hp_s"}
    worst, _ = margins.worst_margin(assembly_controller(scn, "pi-ad", gains))
    assert design.GAIN_MARGIN <= worst < 2.2
    rms = {}
    for label, sets in (("paper design", {}), ("full design", gains)):
        changed = scenario.with_changes(scn, {f"controller.{k}": v for k, v in sets.items()})
        _, m = assembly.execute(changed)
        rms[label] = m["rms_error_m"]
        if label == "full design":
            assert m["share_at_limit"] < 1e-3          # measured 6.5e-5
    assert rms["full design"] < 0.1e-3 < rms["paper design"]


def test_cli_design_and_bode_recording(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader
    out = tmp_path / "bode.rrd"
    r = run_cli("analyze", "frequency", "simple-sine", "--controller", "p-ff", "--design",
                "--rrd", str(out))
    assert r.returncode == 0, r.stderr
    assert "--set controller.kp=" in r.stdout and "worst gain margin" in r.stdout
    chunks = list(RrdReader(str(out)).stream())
    paths = {str(ch.entity_path) for ch in chunks}
    for group in ("plant", "loop"):
        for q in ("magnitude", "phase"):
            assert f"/bode/{group}/{q}/0" in paths, (group, q, paths)
    # on a logarithmic frequency axis: the timeline is 1000 log10(f / Hz)
    data = [ch for ch in chunks if str(ch.entity_path) == "/bode/plant/magnitude/0"
            and not ch.is_static]
    assert data and all(ch.timeline_names == ["log_frequency"] for ch in data)
    from twin.record.bode import log_frequency
    assert list(log_frequency([0.5, 1.0, 10.0, 100.0])) == [-301, 0, 1000, 2000]
    bad = run_cli("analyze", "frequency", "simple-sine", "--controller", "pid", "--design")
    assert bad.returncode == 2 and "--design" in bad.stderr


def test_the_realistic_loop_margin_is_where_the_twin_with_its_sensors_starts_to_oscillate(
        ) -> None:
    """The design pi-ad seen through the realistic sensor model (2 kHz, 1 kHz pressure
    filters, the observer, one sample of delay; noise and quantisation off: the small-signal
    loop): its gain margin at mid-stroke from the loop with the sensor linearised (measured
    2.00 against 2.005 ideal; at 100 mm 1.74 against 2.45), checked on the nonlinear twin with
    the same sensors nudged by a 200 N load step: at 0.9 x the margin the oscillation decays,
    at 1.1 x it grows."""
    from twin import scenario
    from twin.analysis import loop
    from twin.scenario import assembly
    quiet = {"sensing.preset": "realistic", "sensing.pressure_noise_Pa": 0.0,
             "sensing.position_noise_m": 0.0, "sensing.position_resolution_m": 0.0}
    base = scenario.with_changes(scenario.load("simple-sine"),
                                 {"controller.kind": "pi-ad", **quiet})
    ctl = assembly.build_controller(base)
    plant = Plant(P, "paper")
    lp = loop.loop(plant, ctl, 0.1, 0.0, base.controller_period_s,
                   assembly.build_sensor(base))
    ideal = loop.loop(plant, ctl, 0.1).gain_margin
    gm = lp.gain_margin
    assert lp.stable and 1.5 < gm < ideal
    growth = {}
    for factor in (0.9, 1.1):
        g = gm * factor
        scn = scenario.with_changes(base, {
            "controller.kp": ctl.kp * g, "controller.ki": ctl.ki * g,
            "controller.kpl": ctl.kpl * g, "reference.kind": "step",
            "reference.before_m": 0.1, "reference.after_m": 0.1, "reference.rise_time_s": 1.0,
            "load.kind": "step", "load.after_N": 200.0, "load.t0_s": 0.05, "duration_s": 3.6})
        growth[factor] = _oscillation_growth(scn)
    assert growth[0.9] < 1e-3 and growth[1.1] > 0.3, growth


def test_adrc_loop_linearised_from_its_compiled_law_is_its_continuous_design() -> None:
    """ADRC is linear at rest (the ESO, no clamp reached; twin.analysis.loop.LINEAR_FORMS, the
    tuning's loop constraint uses it): its loop from central differences of the compiled law
    around the twin, at the design's weakest position and the step dt, has the continuous
    design's gain margin 2 (twin/control/linear.py on ADRC.linear()) within 1.2 % (measured
    2.0082 against 2.0001: 0.41 %); with the ramp disturbance model at the same bandwidths
    both analyses call the loop unstable."""
    from twin.analysis import loop
    from twin.control import linear
    from twin.control.adrc import ADRC, ADRCConfig
    from twin.control.design import design_adrc
    d = design_adrc(P)
    x = linear.lowest_frequency_position(P)
    const = ADRC(ADRCConfig(**d), P)
    lp = loop.loop(Plant(P, "paper"), const, x)
    assert lp.stable
    assert lp.gain_margin == pytest.approx(linear.gain_margin(P, x, const.linear()), rel=0.012)
    ramp = ADRC(ADRCConfig(**d, disturbance="ramp"), P)
    assert not loop.loop(Plant(P, "paper"), ramp, x).stable
    assert not linear.stable(P, x, ramp.linear(), 1.0)
