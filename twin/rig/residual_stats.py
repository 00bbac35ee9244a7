"""Statistics of a calibration's residual (twin/rig/calibrate.py): the noise level a log shows
on a smooth signal, the residual's integrated autocorrelation time (how many of its samples are
independent), and the misfit above which the residual is model error rather than noise."""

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
