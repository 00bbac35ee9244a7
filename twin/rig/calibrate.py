"""Calibrating the twin to a measured log (``ddh-twin calibrate``): bounded least squares over
plant keys, each Jacobian's runs in parallel, honest 95 % intervals from the profile
likelihood, the parameters the log cannot identify named, the calibrated scenario as TOML.

**The fit.** The twin is replayed as the log says (twin/rig/log.py, open loop on the logged
speed or closed loop on the logged reference) with the plant keys ``theta`` changed; the
residual of every logged channel the twin has (x, v, p_A, p_B, p_acc, n) at every log sample in
the training window, divided by that channel's noise level sigma_c, makes the vector r(theta).
``scipy.optimize.least_squares`` (trust region reflective, bounds) minimises |r|^2 over
u = ln(theta / theta_start) (every fitted key is positive; a change of scale is one of
offset); the Jacobian is forward differences whose p + 1 runs go to a thread pool (the
compiled loop releases the GIL). sigma_c is estimated from the log itself
(:func:`noise_level`). **A growing horizon**: a lightly damped plant rings at its hydraulic
frequency sqrt(beta/M) after every change of speed, and over a long log a wrong frequency wraps
the ringing's phase many times, so the cost has a local minimum every few per cent of M and
beta; the fit is therefore first made on the first HORIZON0_S after the log starts to move
(a few cycles: one basin), then on windows doubling from there to the whole training window,
each from the last one's estimate, each with several starts at the first (:data:`STARTS`).
The position's offset is eliminated in closed form (its residual taken about its mean): the
replay starts at the median of the logged x over the first START_WINDOW_S, whose noise would
otherwise stay in every sample as an offset the other keys bend to absorb (a 0.3 um start
error against 1 um noise moved the damping 2 % in a test), and a position sensor's zero is
the same unknown. For the same reason the start pressures of the logged chambers are fitted
beside the requested keys (``p_a0_bar``, ``p_b0_bar``; ``--keep-start`` takes the log's):
in a closed circuit without leakage the pressure level of the start stays for the whole run,
and the median of ten noisy samples biased the damping by 3 % with an interval that missed the
truth (tested).

After the fit the misfit scale s^2 = max(1, |r|^2 / (N - p)) widens every
interval when the model does not reach the noise level (model error is not noise), and so does
the residuals' correlation: a residual of model error is a smooth signal, not N independent
draws, so its integrated autocorrelation time tau (:func:`correlation_time`, Geyer's initial
positive sequence per channel) divides N into N / tau effective samples and multiplies s^2 by
max(1, tau) (1 for the white noise of a log the model can reach: today's intervals). A misfit
s^2 above MODEL_ERROR_MISFIT or a tau above MODEL_ERROR_TAU is reported as model error.
Neither removes a model's bias, so under model error each interval is also widened to the
delete-a-block jackknife's (:func:`block_jackknife`: the estimate's spread when each fifth of
the training window is left out, which a model error that changes with the motion moves);
above GROSS_MISFIT (the residual 10x the log's noise) the model
does not reach the log and no interval is given (open: the values are the model's effective
ones, kept in ``--out``).

**Intervals.** For each parameter the profile: fixed at values stepping away from the optimum,
the others refitted, until |r|^2 / s^2 has risen by chi^2_1(0.95) = 3.84; the crossing
(linear between the steps) bounds its 95 % interval. A profile that stays below the threshold
up to the key's bound on a side leaves the interval open there: **not identifiable** from this
log on that side. Correlations: Gauss-Newton at the optimum (NaN: a key without effect).
Why scipy and not mujoco.sysid (measured: scripts/compare_sysid.py): docs/usage.md.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin import scenario
from twin.core.errors import ConfigError, DivergenceError
from twin.rig import log as rig_log
from twin.rig import residual_stats as stats
from twin.rig.residual_stats import correlation_time, gauss_newton, noise_level
from twin.scenario.plant_keys import plant_key, plant_value

#: chi^2 with one degree of freedom at 95 %: the profile's rise that bounds an interval.
CHI2_95 = 3.841458820694124
#: How far a profile steps from the estimate, in Gauss-Newton standard errors.
PROFILE_STEPS = (1.0, 2.0, 3.0, 4.5, 7.0, 11.0)
#: The default bounds of a fitted key: this factor below and above its starting value.
DEFAULT_RANGE = 10.0


@dataclass(frozen=True)
class FitKey:
    """One fitted plant key: its dotted name, start value and bounds (SI, the key's unit)."""

    key: str
    start: float
    lo: float
    hi: float


#: Start-state keys that can be fitted beside the plant's (the replay's start pressures).
START_KEYS = ("p_a0_bar", "p_b0_bar")
#: The sensors' delay [s]: the logged channels lag the twin's by it (the speed command not).
DELAY_KEY = "delay_s"


def fit_keys(scn: Any, keys: list[str], bounds: dict[str, tuple[float, float]],
             log: rig_log.RigLog | None = None, start_state: bool = True) -> list[FitKey]:
    """The ``--fit`` keys checked: plant keys with a positive number as their value, or the
    start pressures p_a0_bar, p_b0_bar (from the log's start when the scenario has none; their
    default bounds 0.8 to 1.25 times it). With ``start_state`` the start pressures the log has
    are fitted too, as nuisance keys (module doc)."""
    out = []
    value: Any
    for key in keys:
        parts = key.split(".")
        if key == DELAY_KEY:
            value = 1e-3                             # a first guess: one millisecond
            bounds.setdefault(key, (1e-5, 0.05))
        elif key in START_KEYS:
            value = getattr(scn, key)
            if value is None and log is not None and key[:3] in log.channels:
                t = log.t - log.t[0]
                value = float(np.median(log.channels[key[:3]][t <= rig_log.START_WINDOW_S]))
                value *= 1e-5
            if value is None:
                raise ConfigError(f"--fit {key}: the log has no {key[:3]} and the scenario no "
                                  f"{key}; allowed: --set {key}=FIRST_GUESS")
            bounds.setdefault(key, (0.8 * value, 1.25 * value))
        elif len(parts) != 3 or parts[0] not in ("plant", "perturb"):
            raise ConfigError(f"--fit {key}: allowed: a plant key plant.SECTION.FIELD with its "
                              "unit in the name, SI or datasheet (plant.fluid.bulk_modulus_Pa, "
                              "plant.cylinder.bore_mm), a factor perturb.SECTION.FIELD, or "
                              + ", ".join((*START_KEYS, DELAY_KEY)))
        else:
            # a plant key in its own spelling's unit (bore_mm in mm: fitted as spelled); a
            # perturbation factor from the scenario's (1 when it has none)
            value = plant_value(scn.nominal_plant, *parts[1:3]) if parts[0] == "plant" else (
                None if plant_value(scn.nominal_plant, *parts[1:3]) is None else
                scn.perturb.get(f"{parts[1]}.{plant_key(scn.nominal_plant, *parts[1:3])}", 1.0))
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"--fit {key}: not a numeric key of plant.{parts[1]}; allowed: "
                              "plant keys with a number as their value (docs/model.md), in SI "
                              "or datasheet units")
        if not value > 0.0:
            raise ConfigError(f"--fit {key}: starts at {value!r}; allowed: a key whose start "
                              "value is > 0 (--set it to a first guess)")
        lo, hi = bounds.pop(key, (value / DEFAULT_RANGE, value * DEFAULT_RANGE))
        if not 0.0 < lo < value < hi:
            raise ConfigError(f"--bounds {key}={lo:g}:{hi:g}: allowed: 0 < lo < start "
                              f"({value:g}) < hi")
        out.append(FitKey(key, float(value), float(lo), float(hi)))
    if start_state and log is not None:      # the start pressures: nuisance keys (module doc)
        for key in START_KEYS:
            if key not in keys and key[:3] in log.channels:
                out += fit_keys(scn, [key], {k: v for k, v in bounds.items() if k == key},
                                log, False)
                bounds.pop(key, None)
    if bounds:
        raise ConfigError(f"--bounds {next(iter(bounds))}: not a --fit key; allowed: "
                          + ", ".join(k.key for k in out))
    if len({k.key for k in out}) != len(out):
        raise ConfigError("--fit: a key given twice; allowed: each key once")
    return out


@dataclass
class Problem:
    """The weighted residual of a log against the twin with some plant keys changed."""

    log: rig_log.RigLog
    scn: Any
    keys: list[FitKey]
    drive: str
    train: tuple[float, float]
    workers: int = 2
    sigma: dict[str, float] = field(default_factory=dict)
    runs: int = 0

    def __post_init__(self) -> None:
        t = self.log.t - self.log.t[0]
        self.mask = (t >= self.train[0]) & (t <= self.train[1])
        self.channels = [c for c in rig_log.COMPARED if c in self.log.channels]
        if not self.channels:
            raise ConfigError("calibrate: the log has no channel the twin computes; allowed: "
                              "one of " + ", ".join(rig_log.COMPARED))
        for c in self.channels:
            self.sigma.setdefault(c, noise_level(self.log.channels[c][self.mask]))
        cut = self.log.t[0] + self.train[1]         # replay only as far as the window, and
        after = np.nonzero(self.log.t > cut + 1e-12)[0]   # one sample on (the run ends a step
        last = int(after[0]) if after.size else len(self.log.t) - 1    # before its duration)
        keep = np.arange(len(self.log.t)) <= last
        self.fit_log = rig_log.RigLog(self.log.name, self.log.t[keep],
                                      {k: v[keep] for k, v in self.log.channels.items()})
        self.n = int(self.mask[keep].sum()) * len(self.channels)

    def theta(self, u: np.ndarray) -> dict[str, float]:
        return {k.key: k.start * math.exp(float(ui)) for k, ui in zip(self.keys, u, strict=True)}

    def changed(self, values: dict[str, float]) -> Any:
        """The scenario with the fitted keys (the sensor delay is the comparison's, not the
        scenario's)."""
        return scenario.with_changes(self.scn, {k: v for k, v in values.items()
                                                if k != DELAY_KEY})

    def residual(self, u: np.ndarray) -> np.ndarray:
        """r(u): every channel's (twin - measured) / sigma at the training samples; a run that
        diverges gives a large finite residual (the optimiser steps back)."""
        self.runs += 1
        theta = self.theta(u)
        delay = theta.get(DELAY_KEY, 0.0)
        try:
            result, _ = rig_log.replay(self.fit_log, self.changed(theta), self.drive)
        except DivergenceError:
            return np.full(self.n, 1e6)
        t = self.fit_log.t - self.fit_log.t[0]
        mask = self.mask[:len(t)] & (t <= result.t[-1] + 1e-12)
        parts = []
        for c in self.channels:
            twin_at = np.interp(t[mask] - delay, result.t, result[rig_log.COMPARED[c]])
            r = (twin_at - self.fit_log.channels[c][mask]) / self.sigma[c]
            if c == "x" and r.size:     # the position's offset, eliminated (module doc)
                r = r - float(np.mean(r))
            parts.append(r)
        r = np.concatenate(parts)
        if r.size < self.n:                      # a shorter run: the rest counts as diverged
            r = np.concatenate([r, np.full(self.n - r.size, 1e6)])
        return r

    def jacobian(self, u: np.ndarray, r0: np.ndarray | None = None) -> np.ndarray:
        """Forward differences in u (step 1e-4), the p runs in parallel."""
        h = 1e-4
        base = self.residual(u) if r0 is None else r0
        shifted = [u + h * np.eye(len(u))[j] for j in range(len(u))]
        with ThreadPoolExecutor(max_workers=max(1, self.workers)) as pool:
            cols = list(pool.map(self.residual, shifted))
        return np.column_stack([(c - base) / h for c in cols])


def _solve(problem: Problem, u0: np.ndarray, free: list[int], fixed: dict[int, float],
           max_nfev: int = 60) -> tuple[np.ndarray, float]:
    """least_squares over the free components of u (the fixed ones held): (u, |r|^2)."""
    from scipy.optimize import least_squares
    lo = np.array([math.log(k.lo / k.start) for k in problem.keys])
    hi = np.array([math.log(k.hi / k.start) for k in problem.keys])

    def full(v: np.ndarray) -> np.ndarray:
        u = u0.copy()
        u[free] = v
        for i, val in fixed.items():
            u[i] = val
        return u

    cache: dict[bytes, np.ndarray] = {}

    def fun(v: np.ndarray) -> np.ndarray:
        key = v.tobytes()
        if key not in cache:
            cache[key] = problem.residual(full(v))
        return cache[key]

    def jac(v: np.ndarray) -> np.ndarray:
        return problem.jacobian(full(v), fun(v))[:, free]
    start = np.clip(u0[free], lo[free] + 1e-9, hi[free] - 1e-9)
    sol = least_squares(fun, start, jac=jac, bounds=(lo[free], hi[free]), method="trf",
                        x_scale=1.0, xtol=1e-8, ftol=1e-10, gtol=1e-10, max_nfev=max_nfev)
    u = full(sol.x)
    r = fun(sol.x)
    return u, float(r @ r)


#: Starting points of the fit: the scenario's values and STARTS - 1 more spread over the bounds
#: (scrambled Sobol in ln theta, seed 0), each taken COARSE_NFEV evaluations; the best is then
#: refined. A lightly damped plant's ringing makes the cost multimodal in the mass and the
#: oil's stiffness (a wrong phase of the ringing is a local minimum); one start finds the
#: nearest, not the best.
STARTS = 8
COARSE_NFEV = 8


#: The first horizon of the fit after the log starts to move [s] (module doc).
HORIZON0_S = 0.03


def onset_s(log: rig_log.RigLog, sigma: dict[str, float], window: tuple[float, float]) -> float:
    """When the log starts to move [s from its start]: the first sample at which a compared
    channel leaves its start value by 10 sigma (the window's start when none does)."""
    t = log.t - log.t[0]
    first = window[1]
    for c, sg in sigma.items():
        y = log.channels[c]
        moved = np.nonzero((np.abs(y - np.median(y[t <= t[0] + rig_log.START_WINDOW_S]))
                            > 10.0 * sg) & (t >= window[0]))[0]
        if moved.size:
            first = min(first, float(t[moved[0]]))
    return max(first, window[0])


def _global(problem: Problem, starts: int) -> tuple[np.ndarray, float]:
    """The growing-horizon fit (module doc): the best of ``starts`` coarse fits on the first
    horizon, then each doubled horizon from the last estimate."""
    p = len(problem.keys)
    lo = np.array([math.log(k.lo / k.start) for k in problem.keys])
    hi = np.array([math.log(k.hi / k.start) for k in problem.keys])
    t0, t1 = problem.train
    horizon = onset_s(problem.log, problem.sigma, problem.train) + HORIZON0_S
    ends = []
    while horizon < t1:
        ends.append(horizon)
        horizon = t0 + 2.0 * (horizon - t0)
    ends.append(t1)
    u = np.zeros(p)
    for k, end in enumerate(ends):
        stage = problem if end == t1 else Problem(problem.log, problem.scn, problem.keys,
                                                  problem.drive, (t0, end), problem.workers,
                                                  dict(problem.sigma))
        if k == 0 and starts > 1:
            from scipy.stats import qmc
            m = max(0, math.ceil(math.log2(starts - 1)))
            unit = qmc.Sobol(p, scramble=True, seed=0).random_base2(m)[:starts - 1]
            points = [u] + [lo + (hi - lo) * row for row in unit]
            tried = [_solve(stage, x, list(range(p)), {}, COARSE_NFEV) for x in points]
            u = min(tried, key=lambda t: t[1])[0]
        u, cost = _solve(stage, u, list(range(p)), {})
        if stage is not problem:
            problem.runs += stage.runs
    return u, cost


@dataclass(frozen=True)
class Estimate:
    """One calibrated key: the value, its 95 % interval (None: open, not identified on that
    side) and the Gauss-Newton standard error (relative)."""

    key: str
    start: float
    value: float
    lo95: float | None
    hi95: float | None
    rel_se: float

    @property
    def identified(self) -> bool:
        return self.lo95 is not None and self.hi95 is not None

    def covers(self, true: float) -> bool:
        lo = -math.inf if self.lo95 is None else self.lo95
        hi = math.inf if self.hi95 is None else self.hi95
        return lo <= true <= hi


@dataclass(frozen=True)
class Calibration:
    estimates: list[Estimate]
    correlation: np.ndarray
    cost: float                  # |r|^2 at the optimum
    n: int
    scale: float                 # s^2: the misfit's variance factor (>= 1)
    runs: int
    train: tuple[float, float]
    validate: tuple[float, float] | None
    residuals_train: list[rig_log.Residual]
    residuals_validate: list[rig_log.Residual]
    correlation_time: float = 1.0  # tau of the residuals [samples] (1: white)

    @property
    def n_effective(self) -> float:     # the independent samples: n / max(1, tau)
        return self.n / max(1.0, self.correlation_time)

    @property
    def model_error(self) -> bool:      # misfit or correlation: model error, not noise
        return stats.model_error(self.scale, self.correlation_time)

    @property
    def unreached(self) -> bool:        # the model does not reach the log: no intervals
        return self.scale > stats.GROSS_MISFIT

    def values(self) -> dict[str, float]:
        """The calibrated keys: each estimate, but a key the log cannot identify (its
        interval open on a side) keeps its start value: the log says nothing about it. Where
        the model does not reach the log (no intervals) the estimates of keys with an effect
        are kept: the model's effective values."""
        return {e.key: e.value if e.identified or (self.unreached and math.isfinite(e.rel_se))
                else e.start for e in self.estimates}


def _profile(problem: Problem, u_hat: np.ndarray, i: int, cost: float, scale: float,
             se: float, slope: np.ndarray | None = None) -> tuple[float | None, float | None]:
    """The 95 % interval of parameter i by its profile (module doc), in u. ``slope``: how the
    others' optimum moves with parameter i by Gauss-Newton (cov[:, i] / cov[i, i]); each refit
    starts from the last one moved along it (a nearer start, fewer evaluations)."""
    slope = np.zeros(len(u_hat)) if slope is None else np.nan_to_num(slope)
    k = problem.keys[i]
    bound = {-1: math.log(k.lo / k.start), 1: math.log(k.hi / k.start)}
    free = [j for j in range(len(u_hat)) if j != i]
    step = se if math.isfinite(se) and se > 1e-6 else 0.05
    ends: dict[int, float | None] = {}
    for side in (-1, 1):
        prev_u, prev_d, warm = float(u_hat[i]), 0.0, u_hat.copy()
        ends[side] = None
        for m in PROFILE_STEPS:
            ui = float(u_hat[i]) + side * m * step
            at_bound = side * (ui - bound[side]) >= 0.0
            ui = bound[side] if at_bound else ui
            if free:
                warm, c = _solve(problem, warm + slope * (ui - float(warm[i])), free, {i: ui})
            else:                     # one key: nothing to refit
                r = problem.residual(np.concatenate((warm[:i], [ui], warm[i + 1:])))
                c = float(r @ r)
            d = (c - cost) / scale
            if d >= CHI2_95:          # sqrt(d) is about linear in u (a quadratic profile)
                w = (math.sqrt(CHI2_95) - math.sqrt(max(prev_d, 0.0))) / (
                    math.sqrt(d) - math.sqrt(max(prev_d, 0.0)))
                ends[side] = prev_u + w * (ui - prev_u)
                break
            prev_u, prev_d = ui, d
            if at_bound:
                break
    return ends[-1], ends[1]


def calibrate(log: rig_log.RigLog, scn: Any, keys: list[FitKey], drive: str = "speed",
              train: tuple[float, float] | None = None,
              validate: tuple[float, float] | None = None, workers: int = 2,
              intervals: bool | set[str] = True, starts: int = STARTS) -> Calibration:
    """Fit ``keys`` to the log over the training window (default: the first 70 % of the log)
    and judge the result on the validation window (default: the rest)."""
    span = float(log.t[-1] - log.t[0])
    if train is None:
        train = (0.0, 0.7 * span)
        validate = validate or ((0.7 * span, span) if span > 0 else None)
    for name, win in (("--train", train), ("--validate", validate)):
        if win is not None and not (0.0 <= win[0] < win[1] <= span + 1e-9):
            raise ConfigError(f"{name} {win[0]:g}:{win[1]:g}: allowed: a window within the "
                              f"log's 0:{span:g} s (seconds from its start), start < end")
    problem = Problem(log, scn, keys, drive, train, workers)
    p = len(keys)
    u_hat, cost = _global(problem, starts)
    scale = max(1.0, cost / max(problem.n - p, 1))
    r_hat = problem.residual(u_hat)
    tau = correlation_time(r_hat, len(problem.channels))
    widened = scale * max(1.0, tau)          # the residuals' correlation, module doc
    jac = problem.jacobian(u_hat, r_hat)
    se, corr = gauss_newton(jac, widened)
    jk = (stats.block_jackknife(jac, r_hat, len(problem.channels))
          if stats.model_error(scale, tau) else np.zeros(p))   # model error only
    reached = scale <= stats.GROSS_MISFIT            # else no intervals (module doc)
    estimates = []
    for i, k in enumerate(keys):
        value = k.start * math.exp(float(u_hat[i]))
        lo = hi = None
        if reached and (intervals is True or (intervals and k.key in intervals)):
            slope = corr[:, i] * se / se[i] if math.isfinite(se[i]) and se[i] > 0 else None
            lo_u, hi_u = _profile(problem, u_hat, i, cost, widened, float(se[i]), slope)
            lo_u = None if lo_u is None else min(lo_u, float(u_hat[i] - jk[i]))
            hi_u = None if hi_u is None else max(hi_u, float(u_hat[i] + jk[i]))
            lo = None if lo_u is None else k.start * math.exp(lo_u)
            hi = None if hi_u is None else k.start * math.exp(hi_u)
        estimates.append(Estimate(k.key, k.start, value, lo, hi, float(se[i])))
    fitted = problem.changed(problem.theta(u_hat))
    result, _ = rig_log.replay(log, fitted, drive)
    return Calibration(estimates, corr, cost, problem.n, scale, problem.runs, train, validate,
                       rig_log.residuals(result, log, train),
                       rig_log.residuals(result, log, validate) if validate else [],
                       correlation_time=tau)
