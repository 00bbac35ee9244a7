"""The setpoint aligned to the sensors' latency (``sensing.align_setpoint``, issue 31's protocol):
the feedback compares a measurement tau old with y_d(t - tau), the feed-forward stays on the
current reference, the judged error stays x(t) - y_d(t)."""

from __future__ import annotations

import numpy as np
import pytest

from twin import scenario
from twin.physics.signals import simple_sine
from twin.scenario import assembly
from twin.simulation.runner import align_setpoint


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
    without alignment (measured 0.03333), 0.00042 mm with it (its gains as tuned, not
    retuned); the judged error is the same x(t) - y_d(t) in both."""
    base = scenario.load("simple-sine-f1", ["duration_s=5.0"], controller="pi-ad",
                         sensing="realistic")
    base = scenario.with_changes(base, {"controller.tuned": True})
    off, m_off = assembly.execute(base)
    on, m_on = assembly.execute(scenario.with_changes(base, {"sensing.align_setpoint": True}))
    assert np.array_equal(off["y_d"], on["y_d"])                # judged on the same y_d(t)
    assert np.allclose(on["e"], on["x"] - on["y_d"], rtol=0.0, atol=1e-15)
    assert 0.030e-3 < m_off["rms_error_m"] < 0.036e-3
    assert m_on["rms_error_m"] < m_off["rms_error_m"] / 20.0


def test_the_flag_round_trips_and_is_off_by_default() -> None:
    from twin.scenario import write
    scn = scenario.load("simple-sine", ["sensing.preset=realistic",
                                        "sensing.align_setpoint=true"])
    assert "align_setpoint = true" in write(scn)
    assert scenario.load("simple-sine", ["sensing.preset=realistic"]).sensing.align_setpoint \
        is False
    with pytest.raises(Exception, match=r"^sensing\.align_setpoint: "):
        scenario.load("simple-sine", ["sensing.align_setpoint=2"])
