"""Statistics of a calibration's residual (twin/rig/calibrate.py): the noise level a log shows
on a smooth signal, the residual's integrated autocorrelation time (how many of its samples are
independent), the misfit above which the residual is model error rather than noise, the
Gauss-Newton covariance and the delete-a-block jackknife that widens it for model error."""

from __future__ import annotations

import math

import numpy as np


def noise_level(y: np.ndarray) -> float:
    """sigma of white noise on a signal smooth at the sampling rate (module doc): the median
    absolute third difference over 0.6745 sqrt(20) (a third difference of white noise has the
    variance 20 sigma^2; a motion's contributes its jerk dt^3, and the median ignores the
    corners of its ramps)."""
    d = np.abs(np.diff(y, 3))
    s = float(np.median(d)) / (0.6745 * math.sqrt(20.0)) if d.size else 0.0
    return max(s, 1e-9 * (float(np.ptp(y)) + 1e-300))


#: A misfit variance factor above this (the residual's RMS 1.4 x the noise level the log
#: shows) says the residual is dominated by model error.
MODEL_ERROR_MISFIT = 2.0
#: A correlation time above this [samples] says the residual is a signal (model error), not
#: the white noise of a log the model reaches (tau = 1.00 on the twin's own logs).
MODEL_ERROR_TAU = 2.0
#: Above this (the residual's RMS 10 x the log's noise) the model does not reach the log: a
#: fit's interval would be its precision, not its accuracy, and none is given.
GROSS_MISFIT = 100.0
#: Contiguous blocks of the training window the jackknife leaves out one at a time.
JACKKNIFE_BLOCKS = 5


def model_error(scale: float, tau: float) -> bool:
    """Whether the residual is model error rather than noise: a misfit above
    MODEL_ERROR_MISFIT or a correlation time above MODEL_ERROR_TAU."""
    return scale > MODEL_ERROR_MISFIT or tau > MODEL_ERROR_TAU


def correlation_time(r: np.ndarray, channels: int) -> float:
    """The integrated autocorrelation time [samples] of the weighted residual ``r`` (the
    concatenation of ``channels`` equal parts, one per logged channel): each part's by Geyer's
    initial positive sequence, tau = -1 + 2 sum_m (rho_2m + rho_2m+1) while the pairs are
    positive (1 for white noise), weighted by the part's share of |r|^2."""
    parts = np.array_split(np.asarray(r, dtype=float), max(1, channels))
    taus, weights = [], []
    for x in parts:
        n = x.size
        if n < 4:
            continue
        x = x - float(np.mean(x))
        power = float(x @ x)
        if power <= 0.0:
            continue
        f = np.fft.rfft(x, 2 * n)
        acf = np.fft.irfft(f * np.conj(f))[:n] / power
        tau, m = -1.0, 0
        while 2 * m + 1 < n:
            pair = float(acf[2 * m] + acf[2 * m + 1])
            if pair <= 0.0:
                break
            tau += 2.0 * pair
            m += 1
        taus.append(max(tau, 1e-3))
        weights.append(power)
    if not taus:
        return 1.0
    return float(np.average(taus, weights=weights))


def gauss_newton(jac: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(standard errors in u, correlation matrix) from the Jacobian at the optimum: the keys
    whose column is nil (no effect on the log) get inf and NaN rows; the rest (J^T J)^-1."""
    p = jac.shape[1]
    norms = np.linalg.norm(jac, axis=0)
    seen = norms > 1e-9 * max(float(norms.max()), 1e-300)
    se = np.full(p, math.inf)
    corr = np.full((p, p), math.nan)
    idx = np.nonzero(seen)[0]
    if idx.size:
        sub = jac[:, idx]
        try:
            cov = np.linalg.inv(sub.T @ sub) * scale
        except np.linalg.LinAlgError:
            return se, corr
        s = np.sqrt(np.maximum(np.diag(cov), 0.0))
        se[idx] = s
        corr[np.ix_(idx, idx)] = cov / np.outer(s, s)
    return se, corr


def block_jackknife(jac: np.ndarray, r: np.ndarray, channels: int,
                    blocks: int = JACKKNIFE_BLOCKS) -> np.ndarray:
    """95 % half-widths in u of the linearised delete-a-block jackknife: the residual ``r``
    (``channels`` equal parts, one per logged channel, as :func:`correlation_time`) and its
    Jacobian split in time into ``blocks`` contiguous blocks; leaving block b out moves the
    estimate by d_b = -(J_b^T J_b)^+ J_b^T r_b (one Gauss-Newton step from the optimum on the
    rest); se^2 = (B - 1)/B sum_b (d_b - mean d)^2, times Student's t at 97.5 % with B - 1
    degrees of freedom. A model error that changes with the motion moves d_b; white noise
    gives about the Gauss-Newton error. Zeros for a residual too short to split."""
    n_t = r.size // max(1, channels)
    p = jac.shape[1]
    if blocks < 2 or n_t < 2 * blocks:
        return np.zeros(p)
    from scipy.stats import t as student
    edges = np.linspace(0, n_t, blocks + 1).astype(int)
    moves = []
    for b in range(blocks):
        keep = np.ones(n_t, dtype=bool)
        keep[edges[b]:edges[b + 1]] = False
        rows = np.tile(keep, channels)
        moves.append(-np.linalg.lstsq(jac[rows], r[rows], rcond=None)[0])
    d = np.array(moves)
    se = np.sqrt((blocks - 1) / blocks * ((d - d.mean(axis=0)) ** 2).sum(axis=0))
    return np.asarray(se * float(student.ppf(0.975, blocks - 1)))
