"""What a controller sees: one sensor model, applied alike to every controller of a comparison.

The runner samples the plant at every control instant (the sample rate is the controller's rate)
and hands the true outputs y = (x, v, x'', p_A, p_B) to :class:`Sensor`, which returns what a real
axis would measure or estimate. In this order, per sample:

1. pressure transducers: p + N(0, sigma_p), then a first-order low-pass of bandwidth f_p
   (transducer and anti-aliasing filter), discretised exactly at the sample period T:
   p_f += (1 - exp(-2 pi f_p T)) (p - p_f);
2. encoder: x + N(0, sigma_x), quantised to the resolution q: x_m = q rint(x / q) (ties to
   even);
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

Presets (:data:`PRESETS`, the one home of the named sensor sets): ``[sensing] preset =
"realistic"`` in a scenario, ``--sensing realistic`` on the command line and ``ddh-twin paper
--sensing`` start from the same table, and fields given beside the preset override it.
``sample_period_s`` is the sensors' sample period, which is the controller's period (the runner
samples at every control instant); a scenario that gives it and a different
``controller.period_s`` is refused.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin.core import jit
from twin.core.config import Config, choice, flag, from_fields, integer, num, text
from twin.core.errors import ConfigError
from twin.core.jit import njit
from twin.physics.params import PlantParams

ESTIMATORS = ("true", "observer")

#: Named sensor sets: the fields each sets (the rest keep SensingParams' defaults).
#: ``realistic``, as a DDH servo drive has it (docs/results.md): a 2 kHz sample rate, a 1 um
#: encoder, 0.25 bar (0.1 % of 250 bar) pressure noise through a 1 kHz low-pass, the observer
#: at 100 Hz for v and x'', one sample of delay.
PRESETS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "realistic": {
        "sample_period_s": 5e-4,
        "position_resolution_m": 1e-6,
        "pressure_noise_Pa": 25e3,
        "pressure_bandwidth_Hz": 1000.0,
        "estimator": "observer",
        "observer_bandwidth_Hz": 100.0,
        "delay_samples": 1,
    },
}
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
    sample_period_s: float | None = num(None, "s", "sample period of the sensors and so of the "
                                        "controller (default: controller.period_s, else the "
                                        "physics step)", 0.0, 1.0, True, False, optional=True)
    preset: str = text("ideal", "the preset the other fields start from (sensing.PRESETS)")
    align_setpoint: bool | None = flag(
        None, "every controller's feedback compares the measurement with the setpoint delayed "
        "by the sensors' known latency, the feed-forward on the current reference (the "
        "benchmark protocol, docs/protocol.md; default: true whenever delay_samples > 0; false: "
        "the tables before it)", optional=True)
    assumed_delay_samples: int | None = integer(
        None, "the latency the setpoint alignment assumes, in samples (default: delay_samples; "
        "another value is a latency mismatch, as the tuning's robustness cases use)", 0, 100,
        optional=True)

    @property
    def aligns(self) -> bool:
        """Whether the setpoint is aligned: ``align_setpoint``, or (None) any latency."""
        return self.delay_samples > 0 if self.align_setpoint is None else self.align_setpoint

    @property
    def setpoint_delay_samples(self) -> int:
        """The samples the aligned setpoint lags the reference by (0 when not aligned)."""
        if not self.aligns:
            return 0
        return self.delay_samples if self.assumed_delay_samples is None else \
            self.assumed_delay_samples

    def check_relations(self) -> None:
        if self.preset not in PRESETS:
            raise ConfigError(f"sensing.preset: got {self.preset!r}; allowed: "
                              f"{', '.join(PRESETS)}")

    @property
    def ideal(self) -> bool:
        return (self.position_resolution_m == 0.0 and self.position_noise_m == 0.0
                and self.pressure_noise_Pa == 0.0 and math.isinf(self.pressure_bandwidth_Hz)
                and self.estimator == "true" and self.delay_samples == 0)


def sensing_table(table: object) -> SensingParams:
    """``[sensing]`` of a scenario: its preset (default ``ideal``) with the given fields over it."""
    if not isinstance(table, dict):
        raise ConfigError(f"sensing: got {table!r}; allowed: a table")
    preset = table.get("preset", "ideal")
    if not isinstance(preset, str) or preset not in PRESETS:
        raise ConfigError(f"sensing.preset: got {preset!r}; allowed: {', '.join(PRESETS)}")
    return from_fields(SensingParams, {**PRESETS[preset], **table, "preset": preset},
                       "sensing")


#: The sensor law's parameter array: sigma_p, sigma_x, q, alpha, observer (1/0), l1..l4, A_A,
#: A_B, M, B, k, T, delay_samples; its state: p_A,f, p_B,f, x^, v^, d^, r^, the delay line's
#: head, then the delay line (delay_samples samples of 5 values).
N_SENSOR_PARAMS = 16
N_SENSOR_STATE = 7


@njit
def sense(sp: Any, ss: Any, n_pa: float, n_pb: float, n_x: float, x: float, v: float, a: float,
          p_a: float, p_b: float) -> tuple[float, float, float, float, float]:
    """One sample of the module doc's model, with the noise draws n_pa, n_pb, n_x already
    scaled (zero where the noise is off): returns what the controller receives."""
    p_a += n_pa
    p_b += n_pb
    al = sp[3]
    ss[0] += al * (p_a - ss[0])
    ss[1] += al * (p_b - ss[1])
    p_a, p_b = ss[0], ss[1]
    x += n_x
    q = sp[2]
    if q != 0.0:
        x = q * np.rint(x / q)
    if sp[4] > 0.5:                                   # the extended-state observer
        area_a, area_b, m, damping, spring, T = sp[9], sp[10], sp[11], sp[12], sp[13], sp[14]
        f = p_a * area_a - p_b * area_b - spring * x
        eps = x - ss[2]
        vh, dh = ss[3], ss[4]
        acc = (f - damping * vh + dh) / m
        ss[2] += T * (vh + sp[5] * eps)
        ss[3] = vh + T * (acc + sp[6] * eps)
        ss[4] = dh + T * (ss[5] + sp[7] * eps)
        ss[5] += T * sp[8] * eps
        v = ss[3]
        a = (f - damping * v + ss[4]) / m
    d = int(sp[15])
    if d == 0:
        return x, v, a, p_a, p_b
    j = N_SENSOR_STATE + 5 * int(ss[6])               # the oldest sample leaves the delay line
    out = (ss[j], ss[j + 1], ss[j + 2], ss[j + 3], ss[j + 4])
    ss[j], ss[j + 1], ss[j + 2], ss[j + 3], ss[j + 4] = x, v, a, p_a, p_b
    ss[6] = (ss[6] + 1.0) % d
    return out


class Sensor:
    """The sensor model of the module doc; ``reset`` before a run, then one call per sample
    (:func:`sense`; the compiled closed loop calls the same law with the noise drawn ahead by
    :meth:`noise`)."""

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

    @property
    def setpoint_delay_s(self) -> float:
        """How much older the position setpoint a controller compares its measurement with is
        than the reference (``align_setpoint``: the assumed latency in samples x the sample
        period, known after :meth:`reset`; else 0)."""
        return self.params.setpoint_delay_samples * self.period_s

    def reset(self, y0: tuple[float, float, float, float, float], period_s: float) -> None:
        """Start from the true outputs y0 at rest (the axis is homed and at rest at power-up)."""
        p = self.params
        self.period_s = period_s
        self._rng = random.Random(self._seed)
        alpha = (1.0 if math.isinf(p.pressure_bandwidth_Hz)
                 else 1.0 - math.exp(-2.0 * math.pi * p.pressure_bandwidth_Hz * period_s))
        w = 2.0 * math.pi * p.observer_bandwidth_Hz
        m = self._mass
        self.sp = np.array([
            p.pressure_noise_Pa, p.position_noise_m, p.position_resolution_m, alpha,
            1.0 if p.estimator == "observer" else 0.0,
            4.0 * w, 6.0 * w * w, 4.0 * m * w**3, m * w**4,
            self._area_a, self._area_b, m, self._damping, self._spring, period_s,
            float(p.delay_samples)])
        x, v, _a, p_a, p_b = y0
        d0 = -(p_a * self._area_a - p_b * self._area_b - self._damping * v
               - self._spring * x)               # the load that holds the axis at rest
        self.ss = np.zeros(N_SENSOR_STATE + 5 * p.delay_samples)
        self.ss[:6] = (p_a, p_b, x, v, d0, 0.0)
        for k in range(p.delay_samples):
            self.ss[N_SENSOR_STATE + 5 * k:N_SENSOR_STATE + 5 * k + 5] = y0
        self._law = jit.entry(sense, self.sp, self.ss, *(0.0,) * 8)

    def _draws(self) -> tuple[float, float, float]:
        """This sample's noise, drawn in the model's order (p_A, p_B, then x; each only when
        its noise is on)."""
        p, g = self.params, self._rng.gauss
        n_pa = n_pb = n_x = 0.0
        if p.pressure_noise_Pa:
            n_pa = g(0.0, p.pressure_noise_Pa)
            n_pb = g(0.0, p.pressure_noise_Pa)
        if p.position_noise_m:
            n_x = g(0.0, p.position_noise_m)
        return n_pa, n_pb, n_x

    def noise(self, n_samples: int) -> np.ndarray:
        """The draws of the next ``n_samples`` samples, shape (n_samples, 3)."""
        return np.array([self._draws() for _ in range(n_samples)], dtype=float).reshape(
            n_samples, 3)

    def __call__(self, t: float, y: tuple[float, float, float, float, float]
                 ) -> tuple[float, float, float, float, float]:
        x, v, a, p_a, p_b = y
        return self._law(self.sp, self.ss, *self._draws(), x, v, a,  # type: ignore[no-any-return]
                         p_a, p_b)
