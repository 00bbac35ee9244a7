"""The benchmark protocol (docs/protocol.md): judged cases clear of the stops, the effort
metrics against closed forms, the ADRC baseline, a user's controller from outside the package,
the tuning's constraints and ``ddh-twin benchmark``."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from twin import scenario
from twin.control import CONTROLLERS, linear, plugins
from twin.control.adrc import ADRC, LAYOUT, OBSERVER_RATIO, ADRCConfig, adrc_law
from twin.control.base import velocity_feedforward_rev_per_m
from twin.control.design import design_adrc
from twin.core.errors import ConfigError
from twin.experiments import benchmark, cases, tune
from twin.physics.params import PlantParams
from twin.physics.sensing import PRESETS
from twin.scenario import assembly
from twin.simulation.metrics import reference_activity

ROOT = Path(__file__).resolve().parents[2]
USER = f"{ROOT / 'docs' / 'examples' / 'my_controller.py'}:MyPConfig"


def test_the_judged_cases_stay_clear_of_both_stops_and_start_at_rest() -> None:
    """Every judged reference keeps >= 10 mm from both stops over its 20 s (sampled at the
    physics step) and starts with y_d'(0) = 0, where the run starts at rest at y_d(0)."""
    stroke = PlantParams().cylinder.stroke_m
    assert len(cases.JUDGED) == 6
    for c in cases.JUDGED:
        scn = scenario.with_changes(scenario.load(c.scenario), dict(c.changes))
        ref = scn.reference.build()
        y = ref.sample(np.arange(0.0, scn.duration_s + 1e-9, 1e-4))
        assert y.min() >= cases.CLEARANCE_M - 1e-12, c.name
        assert y.max() <= stroke - cases.CLEARANCE_M + 1e-12, c.name
        assert abs(ref.derivatives(0.0)[1]) < 1e-15, c.name
    for c in cases.HELD_OUT:                     # the paper's own touch the retracted stop
        ref = scenario.load(c.scenario).reference.build()
        assert ref(0.0) == pytest.approx(0.0, abs=1e-15)


def test_reference_activity_is_the_closed_form_of_a_sine() -> None:
    """K_ff y_d' of A sin(w t + phi) + c varies by 4 A w per period: the simple sine over its
    two periods of 20 s has K_ff 8 A w / 20 per second, less the last control period's
    A w sin(w h) (the samples stop one period short of t = 20 s, where y_d' = 0); measured
    exact, to 1e-12."""
    ref = scenario.load("simple-sine").reference.build()
    kff = velocity_feedforward_rev_per_m(PlantParams())
    got = reference_activity(ref, kff, 20.0, 1e-4)
    w = math.pi / 5.0
    want = kff * (8.0 * 0.15 * w - 0.15 * w * math.sin(w * 1e-4)) / 20.0
    assert got == pytest.approx(want, rel=1e-12)


def test_the_command_rate_metrics_of_a_speed_step() -> None:
    """Open loop, a 0 -> 600 rpm speed step: the command's total variation is 10 rev/s over the
    run, and its RMS rate sqrt(sum (delta n)^2 / (h T)) from the per-step commands; the
    reference-less run has no activity ratio."""
    res, m = assembly.execute(scenario.load("open-loop-step", ["record_every=1"]))
    u = res["n_cmd"]
    assert m["chattering_rev_per_s2"] == pytest.approx(10.0 / 2.0, rel=1e-12)
    want = math.sqrt(float(np.sum(np.diff(u) ** 2)) / (1e-4 * 2.0))
    assert m["rms_command_rate_rev_per_s2"] == pytest.approx(want, rel=1e-15)
    assert "command_activity_ratio" not in m         # no reference: no activity to compare


def test_adrc_design_keeps_the_6_dB_margin_at_the_weakest_position() -> None:
    """The design (the largest bandwidth with gain margin 2 at x*, w_o = 3 w_c): measured
    1.90 Hz; its margin at x* is 2 to the bisection's 1e-4 (measured 2.000056)."""
    p = PlantParams()
    d = design_adrc(p)
    assert d["observer_ratio"] == OBSERVER_RATIO
    assert 1.5 < d["bandwidth_Hz"] < 2.5
    ctl = ADRC(ADRCConfig(**d), p)
    gm = linear.gain_margin(p, linear.lowest_frequency_position(p), ctl.linear())
    assert gm == pytest.approx(2.0, rel=1e-4)
    assert ADRCConfig().resolve(p).bandwidth_Hz == d["bandwidth_Hz"]


def _eso_on_its_own_model(ramp: bool, f0: float, rate: float) -> tuple[float, float, float,
                                                                         float]:
    """ADRC's law on the ESO's own plant x' = b0 n + f, f = f0 + rate t (discretised exactly),
    for 60 / (w_o h) samples: (f_hat, the time t_k of the last sample, the disturbance-rate
    estimate, y_d - x)."""
    b0, h = 1e-3, 1e-4
    wc, wo = 2 * math.pi * 2.0, 2 * math.pi * 6.0
    p = LAYOUT.params(wc=wc, wo=wo, b0=b0, dt=h, n_max=1e9, ramp=1.0 if ramp else 0.0)
    st, iv = np.zeros(len(LAYOUT.state_names)), np.zeros(len(LAYOUT.internal_names))
    x, t, t_k = 0.1, 0.0, 0.0
    for k in range(round(60.0 / (wo * h))):
        u = adrc_law(p, st, iv, k, t, x, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0)
        x += h * (b0 * u + f0 + rate * (t + 0.5 * h))
        t_k, t = t, t + h
    return iv[LAYOUT.g.adrc_disturbance], t_k, st[LAYOUT.s.z3], 0.1 - x


def test_the_eso_finds_a_constant_disturbance_on_its_own_model() -> None:
    """f constant: the estimate f_hat reaches f and the error reaches y_d, with either
    disturbance model: every observer pole at exp(-w_o h), so after 60 / (w_o h) samples
    nothing of the start is left (measured: f_hat to 2.5e-14 of f (ramp model 2.4e-12), the
    error 4.9e-12 m (3.7e-12 m), the ramp model's rate 6.1e-13 m/s^2; bounds 1e-13 (1e-11)
    relative, 2e-11 m and 3e-12 m/s^2)."""
    for ramp, rel in ((False, 1e-13), (True, 1e-11)):
        f_hat, _, rate, e = _eso_on_its_own_model(ramp, 0.02, 0.0)
        assert f_hat == pytest.approx(0.02, rel=rel, abs=0.0) and abs(e) < 2e-11, (ramp, f_hat)
        assert abs(rate) < 3e-12


def test_the_ramp_eso_follows_a_moving_disturbance_the_constant_one_lags() -> None:
    """f = f0 + g t. The constant model's estimate lags f over the last interval the measured x
    has seen (t_k - h/2) by g times its delay, 2 / w_o for two poles at w_o (in discrete time
    (2 beta / (1 - beta)) h: the analytic value, measured to 5e-13; bound 3e-12), and the
    error settles where x' = 0:
    y_d - x = -lag / w_c - g / w_o^2 (the continuous-time value; measured within 1.1e-3, the
    discretisation's O(w_o h); bound 5e-3). The ramp model (the generalised ESO) estimates f at
    t_k and its rate g (measured to 6.8e-13 and 2.3e-12 relative; bounds 3e-12 and 1e-11), and the
    error goes to zero: the law cancels f over the coming period, z2 + h z3 / 2 (measured
    2.9e-12 m; bound 1e-11 m; with z2 alone it would settle at -g h / (2 w_c), 2e-7 m)."""
    g, f0 = 0.05, 0.02                                  # m/s^2, m/s
    wc, wo, h = 2 * math.pi * 2.0, 2 * math.pi * 6.0, 1e-4
    f_hat, t_k, _, e = _eso_on_its_own_model(False, f0, g)
    beta = math.exp(-wo * h)
    lag = g * 2.0 * beta / (1.0 - beta) * h             # f - f_hat
    assert f_hat == pytest.approx(f0 + g * (t_k - 0.5 * h) - lag, rel=3e-12, abs=0.0)
    assert e == pytest.approx(-lag / wc - g / wo**2, rel=5e-3)
    f_hat, t_k, rate, e = _eso_on_its_own_model(True, f0, g)
    assert f_hat == pytest.approx(f0 + g * t_k, rel=3e-12, abs=0.0)
    assert rate == pytest.approx(g, rel=1e-11, abs=0.0) and abs(e) < 1e-11


@pytest.mark.parametrize("disturbance, observer_poles", [("constant", 2), ("ramp", 3)])
def test_the_linear_adrc_on_its_own_model_has_the_poles_it_is_designed_for(
        disturbance: str, observer_poles: int) -> None:
    """ADRC.linear() closed around the ESO's own plant x' = b0 n (f = 0): by separation the
    loop's eigenvalues are -w_c and the observer's -w_o, two (constant) or three (ramp) times:
    the characteristic polynomial's coefficients are those of (s + w_c)(s + w_o)^k (compared
    rather than the roots, which a triple root makes ill-conditioned; measured to 3.1e-15 and
    5.1e-15 relative; bound 2e-14)."""
    ctl = ADRC(ADRCConfig(bandwidth_Hz=2.0, observer_ratio=3.0, disturbance=disturbance,
                          limit_rpm=3000.0), PlantParams())
    lc = ctl.linear()
    k = lc.a.shape[0]
    closed = np.zeros((k + 1, k + 1))
    closed[0, 1:] = ctl.b0 * lc.c                        # x' = b0 n, n = C_c z
    closed[1:, 0] = lc.b[:, 0]                           # z' = A_c z + B_c x
    closed[1:, 1:] = lc.a
    got = np.poly(closed)
    want = np.poly(np.array([-ctl.wc] + [-ctl.wo] * observer_poles))
    assert k == observer_poles
    assert np.allclose(got, want, rtol=2e-14, atol=0.0), (got, want)


def test_adrc_runs_and_tracks_with_its_design() -> None:
    """adrc with its design on the judged F1 sine, 5 s, paper fidelity: RMS measured 0.0083 mm,
    bound 0.02 mm; its command no more active than the reference's own plus 5 %."""
    c = cases.JUDGED[1]
    scn = scenario.with_changes(scenario.load(c.scenario),
                                {**c.changes, "controller.kind": "adrc", "duration_s": 5.0})
    _, m = assembly.execute(scn)
    assert m["rms_error_m"] < 0.02e-3
    assert 1.0 < m["command_activity_ratio"] < 1.05


def test_a_users_controller_file_takes_part_as_a_shipped_one(tmp_path: Path) -> None:
    """``--controller FILE.py:CLASS``: loaded, registered under its kind, run, written back by
    the spelling it came from."""
    from twin.scenario import write
    scn = scenario.load("simple-sine-f1", ["duration_s=0.5", "controller.gain=2000"],
                        controller=USER)
    (tmp_path / "mine.toml").write_text(write(scn), encoding="utf-8")
    again = scenario.load(str(tmp_path / "mine.toml"))
    assert again.controller == scn.controller
    assert scn.controller.kind == "my-p" and CONTROLLERS["my-p"].source == USER  # type: ignore[attr-defined]
    _, m = assembly.execute(scn)
    assert m["rms_error_m"] < 1e-3 and m["share_at_limit"] == 0.0
    assert plugins.kind_of(USER) == "my-p"                      # loaded once


def test_a_users_controller_by_entry_point(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                           ) -> None:
    (tmp_path / "ep_ctrl.py").write_text(
        "from dataclasses import dataclass\n"
        "import sys\n"
        f"sys.path.insert(0, {str(ROOT / 'docs' / 'examples')!r})\n"
        "from my_controller import MyPConfig\n"
        "@dataclass(frozen=True, kw_only=True)\n"
        "class EPConfig(MyPConfig):\n"
        "    kind = 'ep-p'\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    point = metadata.EntryPoint(name="ep-p", value="ep_ctrl:EPConfig",
                                group=plugins.ENTRY_POINT_GROUP)
    monkeypatch.setattr(plugins.metadata, "entry_points", lambda group: [point])
    scn = scenario.load("simple-sine", ["duration_s=0.2"], controller="ep-p")
    assert scn.controller.kind == "ep-p"


@pytest.mark.parametrize(("spec", "message"), [
    ("no/such/file.py:X", r"^controller\.kind: 'no/such/file\.py' not found \(looked at "),
    (f"{ROOT / 'docs' / 'examples' / 'my_controller.py'}:Nope", r"has no 'Nope'$"),
    (f"{ROOT / 'docs' / 'examples' / 'my_controller.py'}:MyP",
     r"is <class .*MyP'>; allowed: a subclass of twin\.control\.base\.ControllerConfig$"),
    ("twin.control.pid:PIDConfig", r"has kind 'pid', which is already twin\.control\.pid\."
                                   r"PIDConfig|^$"),
    ("json:loads", r"is <function loads"),
    ("no_such_module_xyz:C", r"'no_such_module_xyz' does not import: ModuleNotFoundError"),
])
def test_a_bad_users_controller_is_one_line(spec: str, message: str) -> None:
    if spec.startswith("twin.control.pid"):          # the shipped class itself: allowed as is
        assert plugins.kind_of(spec) == "pid"
        assert not hasattr(CONTROLLERS["pid"], "source")   # and still written as "pid"
        return
    with pytest.raises(ConfigError, match=message):
        scenario.load("simple-sine", controller=spec)


def test_the_training_set_of_a_setting_with_latency_adds_the_mismatch_cases() -> None:
    realistic = tune.training_set("realistic", seeds_per_case=1)
    assert len(realistic) == len(cases.TRAINING) + 2 == 8
    extra = realistic[len(cases.TRAINING):]
    assert [c.changes["sensing.delay_samples"] for c in extra] == [2, 0]
    assert all(c.survival_only and c.changes["sensing.assumed_delay_samples"] == 1
               for c in extra)
    assert tune.training_set("ideal") == cases.TRAINING
    assert PRESETS["realistic"]["delay_samples"] == 1
    assert len({c.changes["seed"] for c in cases.TRAINING}) == len(cases.TRAINING)


def test_the_tuning_refuses_a_command_more_active_than_the_limit() -> None:
    """Tuned ABSMC (protocol 1) under realistic sensing on the clear F1 sine, 2 s: its command
    varies ~25x the reference's own (measured 23-28 over 20 s), above ACTIVITY_LIMIT = 3, so the
    run is infeasible (0.5 < cost < 1); pi-ad's (1.2) is feasible. A survival-only case costs 0
    when it survives."""
    case = cases.Case("clear F1 2 s", "simple-sine-f1",
                      {**cases.CLEAR_OF_STOPS["simple-sine"], "duration_s": 2.0})
    from twin.control.tuned import tuned_params
    hot = tune.run_case(case, "absmc", "paper", "realistic",
                        {f"controller.{k}": v for k, v in
                         tuned_params("absmc", "paper", "realistic").items()})
    assert hot["status"] == "ok" and hot["too_active"] and 0.5 < hot["cost"] < 1.0
    assert hot["command_activity_ratio"] > tune.ACTIVITY_LIMIT
    calm = tune.run_case(case, "pi-ad", "paper", "realistic",
                         {f"controller.{k}": v for k, v in
                          tuned_params("pi-ad", "paper", "realistic").items()})
    assert not calm["too_active"] and calm["cost"] == calm["rms_error_m"]
    survive = cases.Case(case.name, case.scenario, case.changes, survival_only=True)
    assert tune.run_case(survive, "pi-ad", "paper", "ideal", {})["cost"] == 0.0


def test_the_gains_label_names_the_structure_the_tuning_kept() -> None:
    """A scorecard says which structural variant its values are: the option's value, or the
    name of an option switched on; infeasible last; untuned without an entry."""
    table = {"adrc/paper/ideal": {"params": {"disturbance": "ramp"}, "protocol": 2,
                                  "objective_m": 3e-6, "options": {"disturbance": "ramp"}},
             "absmc/paper/realistic": {"params": {}, "protocol": 2, "objective_m": 0.95,
                                       "options": {"switching": "boundary-layer",
                                                   "projection": True}},
             "pid/paper/ideal": {"params": {"kp": 1.0}, "objective_m": 1e-5}}
    assert benchmark.gains_of("adrc", "paper/ideal", table)[1] == "tuned (protocol 2, ramp)"
    assert benchmark.gains_of("absmc", "paper/realistic", table)[1] == \
        "tuned (protocol 2, projection, boundary-layer, infeasible)"
    assert benchmark.gains_of("pid", "paper/ideal", table) == ({"kp": 1.0},
                                                               "tuned (protocol 1)")
    assert benchmark.gains_of("p-ff", "paper/ideal", table) == (None, "untuned")


def test_the_benchmark_judges_a_users_controller_beside_a_shipped_one() -> None:
    """The user's P+FF (outside the package, untuned defaults) and p-ff (committed values) on the
    mid-stroke family, paper/ideal: a scorecard each with real numbers."""
    out = benchmark.run([plugins.kind_of(USER), "p-ff"], ["paper/ideal"], ["mid-stroke"],
                        seeds=3, workers=2)
    cards = {c["controller"]: c for c in out["scorecards"]}
    assert cards["my-p"]["gains"] == "untuned"
    assert cards["p-ff"]["gains"].startswith("tuned (protocol ")
    assert [r["seed"] for r in out["runs"]] == [0, 0]       # ideal sensing: one seed
    for c in cards.values():
        fam = c["families"]["mid-stroke"]
        assert fam["runs"] == 1 and fam["diverged"] == 0
        assert 0.0 < fam["rms_max_m"] < 1e-3
        assert c["held_out_runs"] == 1
    text = benchmark.table(out)
    assert "my-p" in text and "p-ff" in text


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "twin.cli", *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=600, check=False)


@pytest.mark.parametrize(("args", "message"), [
    (["benchmark", "--setting", "paper/lab"], "--setting: got 'paper/lab'; allowed: "),
    (["benchmark", "--families", "judged,fast"], "--families: got 'fast'; allowed: judged, "),
    (["benchmark", "--seeds", "0", "--families", "judged"], "--seeds: got 0; allowed: "),
    (["benchmark", "open-loop"], "benchmark: got controller 'open-loop'; allowed: "),
    (["benchmark", "nope.py:X"], "benchmark: 'nope.py' not found"),
    (["benchmark", "pid", "--tuned", "missing.json"], "--tuned: 'missing.json' not found"),
])
def test_the_benchmark_refuses_bad_input_in_one_line(args: list[str], message: str,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    res = run_cli(*args)                                  # (in this process)
    assert res.returncode == 2, res.stderr
    assert message in res.stderr and "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_the_benchmark_command_writes_its_json(tmp_path: Path) -> None:
    out = tmp_path / "b.json"
    res = _cli("benchmark", "p-ff", "--setting", "paper/ideal", "--families", "mid-stroke",
               "--json", str(out))
    assert res.returncode == 0, res.stderr
    data = json.loads(out.read_text())
    assert data["scorecards"][0]["controller"] == "p-ff"
    assert data["runs"][0]["status"] == "ok" and "p-ff" in res.stdout
