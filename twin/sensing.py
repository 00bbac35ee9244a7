"""What a controller sees: one sensor model, applied alike to every controller of a comparison.

The runner samples the plant at every control instant (the sample rate is the controller's rate)
and hands the true outputs y = (x, v, x'', p_A, p_B) to :class:`Sensor`, which returns what a real
axis would measure or estimate. In this order, per sample:

1. pressure transducers: p + N(0, sigma_p), then a first-order low-pass of bandwidth f_p
   (transducer and anti-aliasing filter), discretised exactly at the sample period T:
   p_f += (1 - exp(-2 pi f_p T)) (p - p_f);
2. encoder: x + N(0, sigma_x), quantised to the resolution q: x_m = q round(x / q);
3. velocity and acceleration (``estimator``):
   * ``"true"``: v and x'' pass through unchanged. Not measurable on a real axis; it is the
     paper's case (its ABSMC reads x, x', x'' exactly) and the default.
   * ``"observer"``: an extended-state observer on the nominal Newton's law, driven by the
     measured pressures and corrected by the encoder:

         x^' = v^ + l1 (x_m - x^)
         v^' = (p_A,f A_A - p_B,f A_B - B v^ - k x_m + d^) / M + l2 (x_m - x^)
         d^' = r^ + l3 (x_m - x^)                  (d^ estimates the unknown load, -F)
         r^' = l4 (x_m - x^)                       (r^ its rate: a ramp load has no lag)
         x''_est = (p_A,f A_A - p_B,f A_B - B v^ - k x_m + d^) / M

     with l1 = 4 w_o, l2 = 6 w_o^2, l3 = 4 M w_o^3, l4 = M w_o^4 (a fourfold pole at -w_o,
     w_o = 2 pi f_o), integrated by explicit Euler at T. Why this and not differentiation:
     differentiating a 1 um encoder twice at 2 kHz gives an acceleration noise of about
     q / T^2 = 4 m/s^2 before any filter, and a filter slow enough to remove it lags the
     90-170 Hz hydraulic mode; Newton's law on the pressures alone sees that mode without lag
     but misses the load (F1 = 10 kN on 100 kg is 100 m/s^2). The observer takes the fast part
     from the pressures and only the slow load from the encoder.
4. delay: the controller receives the sample taken ``delay_samples`` sample periods earlier
   (conversion and bus time; one sample is the usual assumption of a digital drive).

Ideal sensing (every noise 0, no filter, ``"true"``, no delay) is the paper's case; the runner then
skips the sensor altogether.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from twin.config import Config, choice, integer, num
from twin.params import PlantParams

ESTIMATORS = ("true", "observer")
#: Channels the runner records of what the controller saw, when the sensing is not ideal.
MEASURED_CHANNELS = ("x_meas", "v_meas", "a_meas", "p_a_meas", "p_b_meas")


@dataclass(frozen=True, kw_only=True)
class SensingParams(Config):
    """The sensor model's settings (SI). Defaults: ideal sensing."""

    where = "sensing"
    position_resolution_m: float = num(0.0, "m", "encoder resolution q (0: continuous)", 0.0,
                                       1e-2, False, False)
    position_noise_m: float = num(0.0, "m", "encoder noise sigma_x", 0.0, 1e-2, False, False)
    pressure_noise_Pa: float = num(0.0, "Pa", "transducer noise sigma_p, each chamber", 0.0,
                                   1e7, False, False)
    pressure_bandwidth_Hz: float = num(math.inf, "Hz", "transducer + anti-aliasing low-pass "
                                       "(inf, the default: none)", 0.0, 1e6, True, False,
                                       allow_inf=True)
    estimator: str = choice("true", ESTIMATORS, "velocity and acceleration: true (the paper) | "
                            "observer (module doc)")
    observer_bandwidth_Hz: float = num(50.0, "Hz", "f_o of the observer", 0.0, 1e5, True, False)
    delay_samples: int = integer(0, "samples between measuring and using a value", 0, 100)

    @property
    def ideal(self) -> bool:
        return (self.position_resolution_m == 0.0 and self.position_noise_m == 0.0
                and self.pressure_noise_Pa == 0.0 and math.isinf(self.pressure_bandwidth_Hz)
                and self.estimator == "true" and self.delay_samples == 0)


class Sensor:
    """The sensor model of the module doc; ``reset`` before a run, then one call per sample."""

    def __init__(self, params: SensingParams, nominal: PlantParams, seed: int = 0) -> None:
        self.params = params
        cyl = nominal.cylinder
        self._area_a, self._area_b = cyl.area_a_m2, cyl.area_b_m2
        self._mass, self._damping = cyl.mass_kg, cyl.damping_N_s_per_m
        self._spring = cyl.spring_N_per_m
        self._seed = seed
        self.reset((0.0, 0.0, 0.0, 0.0, 0.0), 1e-4)

    @property
    def ideal(self) -> bool:
        return self.params.ideal

    def reset(self, y0: tuple[float, float, float, float, float], period_s: float) -> None:
        """Start from the true outputs y0 at rest (the axis is homed and at rest at power-up)."""
        p = self.params
        self._rng = random.Random(self._seed)
        self._period = period_s
        self._alpha = (1.0 if math.isinf(p.pressure_bandwidth_Hz)
                       else 1.0 - math.exp(-2.0 * math.pi * p.pressure_bandwidth_Hz * period_s))
        w = 2.0 * math.pi * p.observer_bandwidth_Hz
        m = self._mass
        self._l1, self._l2, self._l3, self._l4 = 4.0 * w, 6.0 * w * w, 4.0 * m * w**3, m * w**4
        x, v, _a, p_a, p_b = y0
        self._pf_a, self._pf_b = p_a, p_b
        self._xh, self._vh = x, v
        self._dh = -(p_a * self._area_a - p_b * self._area_b - self._damping * v
                     - self._spring * x)          # the load that holds the axis at rest
        self._rh = 0.0
        self._queue: list[tuple[float, ...]] = [tuple(y0)] * p.delay_samples

    def __call__(self, t: float, y: tuple[float, float, float, float, float]
                 ) -> tuple[float, float, float, float, float]:
        p = self.params
        x, v, a, p_a, p_b = y
        g = self._rng.gauss
        if p.pressure_noise_Pa:
            p_a += g(0.0, p.pressure_noise_Pa)
            p_b += g(0.0, p.pressure_noise_Pa)
        al = self._alpha
        self._pf_a += al * (p_a - self._pf_a)
        self._pf_b += al * (p_b - self._pf_b)
        p_a, p_b = self._pf_a, self._pf_b
        if p.position_noise_m:
            x += g(0.0, p.position_noise_m)
        q = p.position_resolution_m
        if q:
            x = q * round(x / q)
        if p.estimator == "observer":
            f = p_a * self._area_a - p_b * self._area_b - self._spring * x
            eps = x - self._xh
            vh, dh, m, T = self._vh, self._dh, self._mass, self._period
            acc = (f - self._damping * vh + dh) / m
            self._xh += T * (vh + self._l1 * eps)
            self._vh = vh + T * (acc + self._l2 * eps)
            self._dh = dh + T * (self._rh + self._l3 * eps)
            self._rh += T * self._l4 * eps
            v = self._vh
            a = (f - self._damping * v + self._dh) / m
        sample = (x, v, a, p_a, p_b)
        if self._queue:
            self._queue.append(sample)
            return self._queue.pop(0)     # type: ignore[return-value]
        return sample
