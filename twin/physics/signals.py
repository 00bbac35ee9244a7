"""Time signals: references (with analytic derivatives), load forces and motor speed profiles.

``s.sample(times)`` and ``s.sample_derivatives(times)`` give the values for many times at once
(compiled loops over the same formulas: bit for bit the scalar values), which the runner uses; a
signal without them is called once per time.

Every signal is a callable ``s(t) -> float``; references also give ``s.derivatives(t) ->
(y, y', y'', y''')``, exact for the analytic ones (tests check them against central differences).

Paper signals (section 4; DESIGN.md):
  simple sine        y_d = 0.15 sin(pi/5 t - pi/2) + 0.15                                  [m]
  multi-frequency    y_d = 0.05 [sin(2pi/5 t - pi/2) + sin(pi/5 t - pi/2) + sin(pi/10 t - pi/2)
                              + sin(2pi/25 t - pi/2) + 4]                                    [m]
  F1 = 10000 - 4000 cos(5 t)                                                                  [N]
  F2 = triangle with F1's range and period: 6 kN -> 14 kN -> 6 kN every 2pi/5 s, from 6 kN    [N]
     (its figure is not in the paper's text; DESIGN.md fixes this reading).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from twin.core.errors import ConfigError
from twin.core.jit import njit


@njit
def _sine_sum_values(offset: float, terms: Any, times: Any) -> Any:
    """offset + sum A sin(w t + phi) at every time (SineSum.__call__'s sum, in its order)."""
    out = np.empty(len(times))
    for i in range(len(times)):
        t = times[i]
        y = offset
        for j in range(terms.shape[0]):
            y += terms[j, 0] * math.sin(terms[j, 1] * t + terms[j, 2])
        out[i] = y
    return out


@njit
def _sine_sum(offset: float, terms: Any, times: Any) -> Any:
    """(y, y', y'', y''') of offset + sum A sin(w t + phi) at every time (SineSum)."""
    out = np.empty((len(times), 4))
    for i in range(len(times)):
        t = times[i]
        y, y1, y2, y3 = offset, 0.0, 0.0, 0.0
        for j in range(terms.shape[0]):
            a, w, p = terms[j, 0], terms[j, 1], terms[j, 2]
            s, c = math.sin(w * t + p), math.cos(w * t + p)
            y += a * s
            y1 += a * w * c
            y2 -= a * w * w * s
            y3 -= a * w * w * w * c
        out[i, 0] = y
        out[i, 1] = y1
        out[i, 2] = y2
        out[i, 3] = y3
    return out


class SineSum:
    """offset + sum_i A_i sin(w_i t + phi_i), with exact derivatives."""

    def __init__(self, offset: float, terms: Sequence[tuple[float, float, float]]) -> None:
        self.offset = float(offset)
        self.terms = tuple((float(a), float(w), float(p)) for a, w, p in terms)

    def __call__(self, t: float) -> float:
        y = self.offset
        for a, w, p in self.terms:
            y += a * math.sin(w * t + p)
        return y

    def sample(self, times: Any) -> Any:
        terms = np.array(self.terms, dtype=float).reshape(-1, 3)
        return _sine_sum_values(self.offset, terms, np.asarray(times, dtype=float))

    def sample_derivatives(self, times: Any) -> Any:
        terms = np.array(self.terms, dtype=float).reshape(-1, 3)
        return _sine_sum(self.offset, terms, np.asarray(times, dtype=float))

    def derivatives(self, t: float) -> tuple[float, float, float, float]:
        y, y1, y2, y3 = self.offset, 0.0, 0.0, 0.0
        for a, w, p in self.terms:
            s, c = math.sin(w * t + p), math.cos(w * t + p)
            y += a * s
            y1 += a * w * c
            y2 -= a * w * w * s
            y3 -= a * w * w * w * c
        return y, y1, y2, y3

    @property
    def period_s(self) -> float:
        """Common period of the terms (their frequencies must be rational multiples)."""
        ws = [w for _, w, _ in self.terms if w != 0.0]
        if not ws:
            return math.inf
        base = min(ws)
        # find the smallest k such that every w/base * k is (nearly) an integer
        for k in range(1, 1001):
            if all(abs(w / base * k - round(w / base * k)) < 1e-9 for w in ws):
                return 2.0 * math.pi * k / base
        return math.inf


@njit
def _smoothstep(u: float) -> tuple[float, float, float, float]:
    """Septic smoothstep on [0, 1] and its first three derivatives in u (C3 at both ends)."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0, 0.0
    u2, u3 = u * u, u * u * u
    s = u2 * u2 * (35.0 - 84.0 * u + 70.0 * u2 - 20.0 * u3)
    s1 = 140.0 * u3 * (1.0 - u) ** 3
    s2 = 420.0 * u2 * (1.0 - u) ** 2 * (1.0 - 2.0 * u)
    s3 = 840.0 * u * (1.0 - u) * (1.0 - 5.0 * u + 5.0 * u2)
    return s, s1, s2, s3


class Step:
    """``before`` until ``t0``, then ``after``; blended over ``rise_time`` by a C3 smoothstep."""

    def __init__(self, before: float, after: float, t0: float, rise_time: float = 0.0) -> None:
        if rise_time < 0.0 or not math.isfinite(rise_time):
            raise ConfigError(f"rise_time_s: got {rise_time!r}; allowed: a finite number >= 0")
        self.before, self.after, self.t0, self.rise = float(before), float(after), float(t0), \
            float(rise_time)

    def __call__(self, t: float) -> float:
        return self.derivatives(t)[0]

    def derivatives(self, t: float) -> tuple[float, float, float, float]:
        return _step(self.before, self.after, self.t0, self.rise, t)  # type: ignore[no-any-return]

    def sample(self, times: Any) -> Any:
        return self.sample_derivatives(times)[:, 0]

    def sample_derivatives(self, times: Any) -> Any:
        return _steps(self.before, self.after, self.t0, self.rise,
                      np.asarray(times, dtype=float))


@njit
def _step(before: float, after: float, t0: float, rise: float, t: float
          ) -> tuple[float, float, float, float]:
    """(y, y', y'', y''') of Step at t: a jump at t0, or the septic smoothstep over rise."""
    h = after - before
    if rise == 0.0:
        return (after if t >= t0 else before), 0.0, 0.0, 0.0
    s, s1, s2, s3 = _smoothstep((t - t0) / rise)
    return before + h * s, h * s1 / rise, h * s2 / rise**2, h * s3 / rise**3


@njit
def _steps(before: float, after: float, t0: float, rise: float, times: Any) -> Any:
    out = np.empty((len(times), 4))
    for i in range(len(times)):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _step(before, after, t0, rise, times[i])
    return out


class Triangle:
    """Triangle wave from ``low`` up to ``high`` and back every ``period``, starting at ``low``."""

    def __init__(self, low: float, high: float, period: float) -> None:
        if not period > 0.0:
            raise ConfigError(f"period_s: got {period!r}; allowed: > 0")
        self.low, self.high, self.period = float(low), float(high), float(period)

    def __call__(self, t: float) -> float:
        return _triangle(self.low, self.high, self.period, t)  # type: ignore[no-any-return]

    def sample(self, times: Any) -> Any:
        return _triangles(self.low, self.high, self.period, np.asarray(times, dtype=float))


@njit
def _triangle(low: float, high: float, period: float, t: float) -> float:
    u = t / period
    f = u - math.floor(u)
    tri = 2.0 * f if f < 0.5 else 2.0 - 2.0 * f
    return low + (high - low) * tri


@njit
def _triangles(low: float, high: float, period: float, times: Any) -> Any:
    out = np.empty(len(times))
    for i in range(len(times)):
        out[i] = _triangle(low, high, period, times[i])
    return out


class Table:
    """Piecewise-linear interpolation of (t, value) points, held at the ends."""

    def __init__(self, times: Sequence[float], values: Sequence[float], name: str = "table"
                 ) -> None:
        ts, vs = [float(t) for t in times], [float(v) for v in values]
        if len(ts) < 2 or len(ts) != len(vs):
            raise ConfigError(f"{name}: needs at least two (t, value) rows of equal length")
        if any(not (math.isfinite(a) and math.isfinite(b)) for a, b in zip(ts, vs, strict=True)):
            raise ConfigError(f"{name}: values must be finite numbers")
        if any(b <= a for a, b in zip(ts, ts[1:], strict=False)):
            raise ConfigError(f"{name}: times must be strictly increasing")
        self.ts, self.vs = ts, vs

    def __call__(self, t: float) -> float:
        ts, vs = self.ts, self.vs
        if t <= ts[0]:
            return vs[0]
        if t >= ts[-1]:
            return vs[-1]
        i = bisect.bisect_right(ts, t)
        t0, t1 = ts[i - 1], ts[i]
        return vs[i - 1] + (vs[i] - vs[i - 1]) * (t - t0) / (t1 - t0)


class Constant:
    def __init__(self, value: float) -> None:
        self.value = float(value)

    def __call__(self, t: float) -> float:
        return self.value

    def derivatives(self, t: float) -> tuple[float, float, float, float]:
        return self.value, 0.0, 0.0, 0.0

    def sample(self, times: Any) -> Any:
        return np.full(len(times), self.value)

    def sample_derivatives(self, times: Any) -> Any:
        out = np.zeros((len(times), 4))
        out[:, 0] = self.value
        return out


# -- the paper's signals -------------------------------------------------------------------------

def simple_sine() -> SineSum:
    return SineSum(0.15, [(0.15, math.pi / 5.0, -math.pi / 2.0)])


def multi_sine() -> SineSum:
    ws = (2.0 * math.pi / 5.0, math.pi / 5.0, math.pi / 10.0, 2.0 * math.pi / 25.0)
    return SineSum(0.2, [(0.05, w, -math.pi / 2.0) for w in ws])


def load_f1() -> SineSum:
    """F1 = 10000 - 4000 cos(5 t) [N]."""
    return SineSum(10000.0, [(4000.0, 5.0, -math.pi / 2.0)])


def load_f2() -> Triangle:
    """F2: triangle 6 kN -> 14 kN -> 6 kN, period 2 pi / 5 s (DESIGN.md's reading)."""
    return Triangle(6000.0, 14000.0, 2.0 * math.pi / 5.0)


class SplineReference:
    """A user's reference from (t, y) samples: a quintic interpolating spline (smoothing = 0) or a
    cubic smoothing spline (scipy ``make_smoothing_spline`` with ``lam = smoothing``), held
    constant outside the samples. Its derivatives are the spline's, so up to y''' exist."""

    def __init__(self, times: Sequence[float], values: Sequence[float], smoothing: float = 0.0
                 ) -> None:
        from scipy.interpolate import make_interp_spline, make_smoothing_spline

        Table(times, values, "reference.file")          # same checks as a table
        if smoothing > 0.0:
            self.spline = make_smoothing_spline(times, values, lam=smoothing)
        else:
            if len(times) < 6:
                raise ConfigError("reference.file: an interpolating (quintic) spline needs at "
                                  "least 6 rows; give more rows or a smoothing > 0")
            self.spline = make_interp_spline(times, values, k=5)
        self.t0, self.t1 = float(times[0]), float(times[-1])
        self.d = [self.spline.derivative(i) for i in (1, 2, 3)]

    def __call__(self, t: float) -> float:
        return self.derivatives(t)[0]

    def derivatives(self, t: float) -> tuple[float, float, float, float]:
        if t < self.t0 or t > self.t1:
            return float(self.spline(min(max(t, self.t0), self.t1))), 0.0, 0.0, 0.0
        return (float(self.spline(t)), float(self.d[0](t)), float(self.d[1](t)),
                float(self.d[2](t)))


def sample(signal: Any, times: np.ndarray) -> np.ndarray:
    """signal(t) at every time: its vectorised ``sample(times)`` when it has one, else one call
    per time (the signals of twin/physics/signals.py have one)."""
    times = np.asarray(times, dtype=float)
    vectorised = getattr(signal, "sample", None)
    if vectorised is not None:
        return np.ascontiguousarray(vectorised(times), dtype=float)
    return np.array([signal(float(t)) for t in times], dtype=float)


def sample_derivatives(reference: Any, times: np.ndarray) -> np.ndarray:
    """y_d and its first three derivatives at every time, shape (len(times), 4): the reference's
    vectorised ``sample_derivatives`` when it has one, else one ``derivatives`` call per time."""
    vectorised = getattr(reference, "sample_derivatives", None)
    if vectorised is not None:
        return np.asarray(vectorised(times), dtype=float).reshape(len(times), 4)
    return np.array([reference.derivatives(float(t)) for t in times], dtype=float).reshape(
        len(times), 4)
