"""Linear analysis of the baselines on the linearised ``paper`` plant: eigenvalues, gain margins.

The plant about a rest position x0 (ideal motor, n the input [rev/s]), states (x, v, p_A, p_B):

    x'   = v
    v'   = (A_A p_A - A_B p_B - B v - k x) / M
    p_A' = beta/V_A(x0) ( D_A eta_A n - A_A v - c_i (p_A - p_B) - c_e p_A)
    p_B' = beta/V_B(x0) (-D_B eta_B n + A_B v + c_i (p_A - p_B) - c_e p_B)

A linear controller with state xi reads m = (x, v, p_A, p_B) (reference 0: regulation; feed-forward
does not move the poles):

    xi' = A_c xi + B_c m,     n = g (C_c xi + D_c m)

``g`` is a factor on the controller's output: the loop broken at the motor-speed command, where
the gain margin of a single-input loop is defined. The **gain margin** is the smallest g > 1 at
which a closed-loop eigenvalue reaches the right half plane (6 dB: g = 2). Without leakage the
plant has one structural zero eigenvalue, the common pressure level, which neither pump nor piston
sees; it moves nothing and is left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.physics.params import PlantParams

#: Positions at which margins are checked over the stroke (fractions of the stroke).
STROKE_FRACTIONS = tuple(i / 20.0 for i in range(21))


@dataclass(frozen=True)
class LinearController:
    """(A_c, B_c, C_c, D_c) of a controller's feedback part; m = (x, v, p_A, p_B)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray


def plant_matrices(params: PlantParams, x0: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the linearised plant at x0 (module doc)."""
    cyl, pumps, beta = params.cylinder, params.pumps, params.fluid.bulk_modulus_Pa
    aa, ab, m = cyl.area_a_m2, cyl.area_b_m2, cyl.mass_kg
    ka, kb = beta / cyl.volume_a_m3(x0), beta / cyl.volume_b_m3(x0)
    ci, ce = cyl.internal_leakage_m3_per_s_Pa, cyl.external_leakage_m3_per_s_Pa
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1] = (-cyl.spring_N_per_m / m, -cyl.damping_N_s_per_m / m, aa / m, -ab / m)
    a[2] = (0.0, -ka * aa, -ka * (ci + ce), ka * ci)
    a[3] = (0.0, kb * ab, kb * ci, -kb * (ci + ce))
    b = np.array([0.0, 0.0, ka * pumps.displacement_a_m3_per_rev * pumps.efficiency_a,
                  -kb * pumps.displacement_b_m3_per_rev * pumps.efficiency_b])
    return a, b


def state_matrix(params: PlantParams, x0: float, ctl: LinearController, g: float = 1.0
                 ) -> np.ndarray:
    """The closed loop's state matrix (continuous plant + controller), the controller's output
    scaled by g."""
    ap, bp = plant_matrices(params, x0)
    nc = ctl.a.shape[0]
    a = np.zeros((4 + nc, 4 + nc))
    a[:4, :4] = ap + g * np.outer(bp, ctl.d)
    a[:4, 4:] = g * np.outer(bp, ctl.c)
    a[4:, :4] = ctl.b
    a[4:, 4:] = ctl.a
    return a


def eigenvalues(params: PlantParams, x0: float, ctl: LinearController, g: float = 1.0
                ) -> np.ndarray:
    """Closed-loop eigenvalues without the structural zero of the leak-free plant."""
    eig: np.ndarray = np.linalg.eigvals(state_matrix(params, x0, ctl, g))
    kept: np.ndarray = eig[np.abs(eig) > 1e-6]
    return kept


def stable(params: PlantParams, x0: float, ctl: LinearController, g: float = 1.0) -> bool:
    return bool(np.max(eigenvalues(params, x0, ctl, g).real) < 0.0)


def gain_margin(params: PlantParams, x0: float, ctl: LinearController, g_max: float = 1e4
                ) -> float:
    """Smallest factor g on the controller output that makes the loop unstable (module doc);
    0 when it is unstable already at g -> 0+, inf when stable up to ``g_max``.

    A log grid finds the first unstable factor, bisection refines it to 1e-6 relative.
    """
    grid = np.geomspace(1e-3, g_max, 241)
    prev = None
    for g in grid:
        if not stable(params, x0, ctl, float(g)):
            if prev is None:
                return 0.0
            lo, hi = prev, float(g)
            while hi / lo - 1.0 > 1e-6:
                mid = math.sqrt(lo * hi)
                lo, hi = (mid, hi) if stable(params, x0, ctl, mid) else (lo, mid)
            return hi
        prev = float(g)
    return math.inf


def worst_margin(params: PlantParams, ctl: LinearController) -> tuple[float, float]:
    """(smallest gain margin over the stroke, the position where it is) [-, m]."""
    stroke = params.cylinder.stroke_m
    best = (math.inf, 0.0)
    for f in STROKE_FRACTIONS:
        gm = gain_margin(params, f * stroke, ctl)
        if gm < best[0]:
            best = (gm, f * stroke)
    return best


def lowest_frequency_position(params: PlantParams) -> float:
    """The position of the lowest hydraulic eigenfrequency [m] (golden-section on the stroke)."""
    from scipy.optimize import minimize_scalar
    stroke = params.cylinder.stroke_m
    res = minimize_scalar(params.hydraulic_frequency_Hz, bounds=(0.0, stroke), method="bounded",
                          options={"xatol": 1e-6 * stroke})
    return float(res.x)


def damping_ratios(params: PlantParams, x0: float, ctl: LinearController, g: float = 1.0
                   ) -> np.ndarray:
    """zeta = -Re/|lambda| of each closed-loop eigenvalue (structural zero left out)."""
    eig = eigenvalues(params, x0, ctl, g)
    out: np.ndarray = -eig.real / np.abs(eig)
    return out
