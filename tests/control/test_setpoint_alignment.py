"""The setpoint aligned to the sensors' latency (``sensing.align_setpoint``, issue 31's protocol):
the feedback compares a measurement tau old with y_d(t - tau), the feed-forward stays on the
current reference, the judged error stays x(t) - y_d(t)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from twin import scenario
from twin.physics.signals import simple_sine
from twin.scenario import assembly
from twin.simulation.blocks import align_setpoint


class _Latency:
    def __init__(self, tau_s: float) -> None:
        self.setpoint_delay_s = tau_s


def test_only_the_position_setpoint_moves_by_the_latency() -> None:
    ref = simple_sine()
    t = np.arange(0.0, 2.0, 5e-4)
    refs = np.array([ref.derivatives(float(x)) for x in t])
    before = refs.copy()
    align_setpoint(refs, ref, t, _Latency(5e-4))
    assert np.array_equal(refs[:, 1:], before[:, 1:])           # the feed-forward: at t
    want = np.array([ref(max(float(x) - 5e-4, 0.0)) for x in t])
    assert np.array_equal(refs[:, 0], want)                     # y_d(t - tau), y_d(0) first
    align_setpoint(before, ref, t, None)                        # ideal sensing: nothing
    assert np.array_equal(before[:, 0], np.array([ref(float(x)) for x in t]))


def test_a_tuned_baseline_is_no_longer_held_at_the_delay_floor() -> None:
    """pi-ad* under realistic sensing (one sample of 0.5 ms delay): RMS(y_d') tau = 0.0333 mm
    without alignment (measured 0.03328), 0.00073 mm with it (the committed protocol-2 gains,
    tuned with alignment on; 0.00042 with protocol 1's); the judged error is the same
    x(t) - y_d(t) in both."""
    base = scenario.load("simple-sine-f1", ["duration_s=5.0"], controller="pi-ad",
                         sensing="realistic")
    base = scenario.with_changes(base, {"controller.tuned": True})
    off, m_off = assembly.execute(scenario.with_changes(base, {"sensing.align_setpoint": False}))
    on, m_on = assembly.execute(base)                           # the default under latency
    assert np.array_equal(off["y_d"], on["y_d"])                # judged on the same y_d(t)
    assert np.allclose(on["e"], on["x"] - on["y_d"], rtol=0.0, atol=1e-15)
    assert 0.030e-3 < m_off["rms_error_m"] < 0.036e-3
    assert m_on["rms_error_m"] < m_off["rms_error_m"] / 20.0


def test_the_flag_round_trips_and_is_on_whenever_there_is_latency(tmp_path: Path) -> None:
    from twin.scenario import write
    scn = scenario.load("simple-sine", ["sensing.preset=realistic",
                                        "sensing.align_setpoint=false"])
    assert "align_setpoint = false" in write(scn)
    (tmp_path / "off.toml").write_text(write(scn), encoding="utf-8")
    assert scenario.load(str(tmp_path / "off.toml")).sensing.aligns is False
    realistic = scenario.load("simple-sine", ["sensing.preset=realistic"]).sensing
    assert realistic.align_setpoint is None and realistic.aligns
    assert realistic.setpoint_delay_samples == realistic.delay_samples == 1
    assert "align_setpoint" not in write(scenario.load("simple-sine",
                                                       ["sensing.preset=realistic"]))
    assert not scenario.load("simple-sine").sensing.aligns          # no latency: nothing
    mismatch = scenario.load("simple-sine", ["sensing.preset=realistic",
                                             "sensing.delay_samples=2",
                                             "sensing.assumed_delay_samples=1"]).sensing
    assert mismatch.setpoint_delay_samples == 1
    with pytest.raises(Exception, match=r"^sensing\.align_setpoint: "):
        scenario.load("simple-sine", ["sensing.align_setpoint=2"])
    with pytest.raises(Exception, match=r"^sensing\.assumed_delay_samples: "):
        scenario.load("simple-sine", ["sensing.assumed_delay_samples=-1"])


def test_a_latency_mismatch_moves_only_the_setpoint_by_the_assumed_latency() -> None:
    """delay 2 samples, alignment assuming 1: the setpoint column is y_d(t - 1 sample)."""
    from twin.physics.sensing import Sensor
    scn = scenario.load("simple-sine", ["sensing.preset=realistic", "sensing.delay_samples=2",
                                        "sensing.assumed_delay_samples=1"])
    sensor = Sensor(scn.sensing, scn.nominal_plant)
    sensor.reset((0.0,) * 5, 5e-4)
    assert sensor.setpoint_delay_s == pytest.approx(5e-4, rel=1e-15)
