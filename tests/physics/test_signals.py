"""Controller issue, test 1: analytic reference derivatives against central differences."""

from __future__ import annotations

import numpy as np
import pytest

from twin.physics import signals

H = 1e-5           # central-difference step [s]; error O(H^2 y''') is far below 1e-6 relative


@pytest.mark.parametrize("ref", [signals.simple_sine(), signals.multi_sine(),
                                 signals.Step(0.0, 0.2, 0.5, 1.0)],
                         ids=["simple-sine", "multi-sine", "smooth-step"])
def test_derivatives_match_central_differences(ref) -> None:
    ts = np.linspace(0.05, 19.9, 397) if not isinstance(ref, signals.Step) else \
        np.linspace(0.52, 1.48, 97)
    for t in ts:
        d = ref.derivatives(float(t))
        lo, hi = ref.derivatives(float(t) - H), ref.derivatives(float(t) + H)
        for k in range(3):
            fd = (hi[k] - lo[k]) / (2 * H)
            scale = max(abs(d[k + 1]), 1e-3 * max(abs(v) for v in d[1:]))
            assert abs(fd - d[k + 1]) <= 1e-6 * scale + 1e-12, (t, k, fd, d[k + 1])


def test_paper_signals_values() -> None:
    """Values from the formulas of DESIGN.md."""
    assert signals.simple_sine()(0.0) == pytest.approx(0.0, abs=1e-15)
    assert signals.simple_sine()(5.0) == pytest.approx(0.3)
    assert signals.multi_sine()(0.0) == pytest.approx(0.0, abs=1e-15)
    assert signals.load_f1()(0.0) == pytest.approx(6000.0)
    assert signals.load_f1()(np.pi / 5) == pytest.approx(14000.0)
    f2 = signals.load_f2()
    assert f2(0.0) == 6000.0 and f2(np.pi / 5) == pytest.approx(14000.0)
    assert f2(np.pi / 10) == pytest.approx(10000.0)
    assert signals.simple_sine().period_s == pytest.approx(10.0)
    assert signals.multi_sine().period_s == pytest.approx(100.0)   # lcm of 5, 10, 20, 25 s


def test_spline_reference_from_a_table() -> None:
    t = np.linspace(0.0, 10.0, 101)
    y = 0.1 + 0.05 * np.sin(0.5 * t)
    ref = signals.SplineReference(t, y)
    d = ref.derivatives(3.0)
    assert d[0] == pytest.approx(0.1 + 0.05 * np.sin(1.5), abs=1e-8)
    assert d[1] == pytest.approx(0.025 * np.cos(1.5), rel=1e-4)
    assert d[2] == pytest.approx(-0.0125 * np.sin(1.5), rel=1e-3)
