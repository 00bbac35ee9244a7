"""The compiled hot loop (twin/core/jit.py): one implementation, so the same code runs compiled and
as plain Python (NUMBA_DISABLE_JIT=1) with the same numbers; the compiled closed loop and the Python
path around the compiled plant agree; a user's controller runs on either path."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from twin import scenario
from twin.control.base import (
    Channel,
    Controller,
    Kernel,
    kernel_function,
    velocity_feedforward_rev_per_m,
)
from twin.core import jit
from twin.physics.params import PlantParams
from twin.physics.plant import Plant
from twin.physics.signals import load_f1, simple_sine
from twin.scenario import assembly
from twin.simulation.runner import simulate

#: Short runs covering every compiled part: each controller kernel, both fidelities, the
#: entrained-air fluid, seal friction, the open circuit with case drains, and a controller
#: period of 3 physics steps with record_every 7.
CASES = {
    "absmc": ["simple-sine-f1"],
    "pid-full": ["simple-sine-f2", "--set", "fidelity=full", "--set", "controller.kind=pid"],
    "pff-period": ["multi-sine-f1", "--set", "controller.kind=p-ff", "--set",
                   "controller.period_s=3e-4", "--set", "record_every=7"],
    "piad-air-friction": ["simple-sine-f1", "--set", "fidelity=full", "--set",
                          "controller.kind=pi-ad", "--set", "plant.fluid.model=entrained-air",
                          "--set", "plant.cylinder.coulomb_friction_N=200",
                          "--set", "plant.cylinder.breakaway_friction_N=300"],
    "open-loop": ["open-loop-step"],
    "open-circuit": ["open-circuit-p", "--set", "plant.pumps.case_drain_a_m3_per_s_Pa=1e-12"],
    "piad-sensed": ["multi-sine-f2", "--set", "controller.kind=pi-ad", "--set", "seed=3",
                    "--set", "sensing.position_noise_m=2e-7",
                    "--set", "sensing.preset=realistic"],
}

SCRIPT = r"""
import json, sys
import numpy as np
from twin import scenario
from twin.scenario import assembly
from twin.experiments import paper
cases = json.loads(sys.argv[1])
out = {}
for name, args in cases.items():
    sets = [args[i + 1] for i in range(1, len(args) - 1, 2)]
    scn = scenario.load(args[0], sets + ["duration_s=0.3"])
    r, _ = assembly.execute(scn, keep_steps=True)
    out[name] = {"names": list(r.names), "data": r.data.tolist(), "steps": r.steps.tolist()}
json.dump(out, open(sys.argv[2], "w"))
"""


def _run(tmp_path: Path, disable_jit: bool) -> dict[str, Any]:
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1" if disable_jit else "0"}
    path = tmp_path / f"out-{int(disable_jit)}.json"
    subprocess.run([sys.executable, "-c", SCRIPT, json.dumps(CASES), str(path)], env=env,
                   check=True, capture_output=True, text=True)
    return json.loads(path.read_text())  # type: ignore[no-any-return]


@pytest.mark.slow
def test_the_same_code_runs_compiled_and_as_plain_python(tmp_path: Path) -> None:
    """Every recorded value of seven short runs is bit for bit the same with NUMBA_DISABLE_JIT=1
    (the functions run as Python, mj_step through ctypes) as compiled."""
    plain = _run(tmp_path, True)
    compiled = _run(tmp_path, False)
    for name in CASES:
        assert plain[name]["names"] == compiled[name]["names"]
        a, b = np.array(plain[name]["data"]), np.array(compiled[name]["data"])
        assert a.shape == b.shape and a.shape[0] > 0, name
        assert np.array_equal(a, b, equal_nan=True), name
        assert np.array_equal(np.array(plain[name]["steps"]), np.array(compiled[name]["steps"]),
                              equal_nan=True), name


class _PythonOnly(Controller):
    """Wraps a shipped controller and hides its kernel: the runner's Python path."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name, self.channels = inner.name, inner.channels  # type: ignore[misc]
        self.reference_derivatives = inner.reference_derivatives  # type: ignore[misc]

    @property
    def meta(self) -> dict[str, Any]:
        return self.inner.meta  # type: ignore[no-any-return]

    def reset(self, plant: object, period_s: float) -> None:
        self.inner.reset(plant, period_s)

    def update(self, t: float, y: Any, ref: Any) -> float:
        return self.inner.update(t, y, ref)  # type: ignore[no-any-return]

    @property  # type: ignore[override]
    def internals(self) -> tuple[float, ...]:
        return self.inner.internals  # type: ignore[no-any-return]


@pytest.mark.parametrize("kind", ["absmc", "pid", "p-ff", "pi-ad", "pi-ad-sensed"])
def test_compiled_closed_loop_equals_the_python_path(kind: str) -> None:
    """The compiled closed loop and the Python loop around the compiled plant (a controller
    without a kernel, called at every control instant; the sensor model called from Python)
    record the same numbers, bit for bit."""
    changes: dict[str, Any] = {"controller.kind": kind.removesuffix("-sensed"),
                               "duration_s": 0.5, "controller.period_s": 2e-4,
                               "record_every": 3}
    if kind.endswith("-sensed"):
        changes.update({"sensing.preset": "realistic", "controller.period_s": 2e-4,
                        "sensing.sample_period_s": 2e-4, "sensing.position_noise_m": 2e-7})
    scn = scenario.with_changes(scenario.load("simple-sine-f1"), changes)
    compiled, _ = assembly.execute(scn, keep_steps=True)
    ctl = assembly.build_controller(scn)
    plant = Plant(scn.true_plant, scn.fidelity, scn.dt_s)
    python = simulate(plant, _PythonOnly(ctl), load_f1(), 0.5, reference=simple_sine(),
                      control_period_s=2e-4, record_every=3, sensor=assembly.build_sensor(scn),
                      keep_steps=True)
    assert compiled.names == python.names
    assert np.array_equal(compiled.data, python.data, equal_nan=True)
    assert np.array_equal(compiled.steps, python.steps, equal_nan=True)


def _user_law(p: Any, st: Any, iv: Any, i: int, t: float, x: float, v: float, a: float,
              p_a: float, p_b: float, yd: float, yd1: float, yd2: float, yd3: float) -> float:
    """A user's P + feed-forward written as a kernel: u = K_ff y_d' + Kp (y_d - x)."""
    u = p[1] * yd1 + p[0] * (yd - x)
    iv[0] = u
    return float(u)


USER_KERNEL = kernel_function(_user_law)


class _UserController(Controller):
    name = "user-pff"
    channels = (Channel("u", "rev/s", "u"),)

    def __init__(self, compiled: bool) -> None:
        self._p = np.array([127.84, velocity_feedforward_rev_per_m(PlantParams())])
        self._st = np.zeros(0)
        self._iv = np.zeros(1)
        self.compiled = compiled

    def kernel(self, control_times: Any) -> Kernel | None:
        return Kernel(USER_KERNEL, self._p, self._st, self._iv) if self.compiled else None

    def reset(self, plant: object, period_s: float) -> None:
        self._iv[:] = 0.0

    def update(self, t: float, y: Any, ref: Any) -> float:
        u = self._p[1] * ref[1] + self._p[0] * (ref[0] - y[0])
        self._iv[0] = u
        return float(u)

    @property  # type: ignore[override]
    def internals(self) -> tuple[float, ...]:
        return (float(self._iv[0]),)


def test_a_users_controller_runs_in_python_and_as_a_kernel() -> None:
    """A controller with only reset/update runs (Python path); the same law as a cfunc kernel
    runs compiled; both give the same run."""
    runs = []
    for compiled in (False, True):
        plant = Plant()
        runs.append(simulate(plant, _UserController(compiled), load_f1(), 0.5,
                             reference=simple_sine()))
    assert np.allclose(runs[0].data, runs[1].data, rtol=1e-12, atol=1e-12, equal_nan=True)
    assert np.max(np.abs(runs[1]["e"])) < 1e-4     # it tracks (measured 49 um in 0.5 s)


def test_step_by_step_advance_equals_the_runner() -> None:
    """An environment loop from Python: every 1 ms (10 physics steps) read the plant, compute a
    command and hold it with Plant.advance; the same law in the runner (Python path, same
    period) gives the same rows. Bad arguments are one-line errors."""
    from twin.core.errors import ConfigError
    ref, load = simple_sine(), load_f1()
    kp, kff = 127.84, velocity_feedforward_rev_per_m(PlantParams())
    plant = Plant()
    plant.reset(x0=ref(0.0), load0=load(0.0))
    rows = []
    for k in range(0, 2000, 10):
        t = k * 1e-4
        yd, yd1 = ref.derivatives(t)[:2]
        u = kff * yd1 + kp * (yd - plant.outputs(load(t))[0])
        rows.append(plant.advance(u, np.array([load((k + i) * 1e-4) for i in range(10)]), 10))
    env = np.vstack(rows)
    ctl = _UserController(False)
    ctl._p[:] = (kp, kff)
    r = simulate(Plant(), ctl, load, 0.2, reference=ref, control_period_s=1e-3)
    plant_cols = [r.names.index("x"), r.names.index("p_a"), r.names.index("n")]
    assert np.array_equal(env[:, [0, 3, 6]], r.data[:, plant_cols])
    with pytest.raises(ConfigError, match=r"^n_steps: got 2\.5; allowed: an integer >= 1$"):
        plant.advance(0.0, 0.0, 2.5)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"^load: got shape \(3,\); allowed"):
        plant.advance(0.0, np.zeros(3), 2)


def test_mujocos_timer_callback_is_cleared_and_changes_nothing() -> None:
    """The plant clears the bindings' clock callback once (twin.core.jit.mujoco_timer): MuJoCo's
    step timer then stays at zero, and a run is bit for bit the run with the timers on."""
    import mujoco

    from twin.core import jit
    scn = scenario.load("simple-sine-f1", ["fidelity=full", "duration_s=0.2"])
    runs = {}
    try:
        for on in (True, False):
            jit.mujoco_timer(on)
            plant = Plant(scn.true_plant, scn.fidelity, scn.dt_s)
            plant.advance(1.0, 0.0, 50)
            step = plant.data.timer[int(mujoco.mjtTimer.mjTIMER_STEP)]
            runs[on] = (assembly.execute(scn, keep_steps=True)[0], step.duration)
    finally:
        jit.mujoco_timer(jit.keep_mujoco_timers())
    assert runs[True][1] > 0.0 and runs[False][1] == 0.0
    assert np.array_equal(runs[True][0].data, runs[False][0].data, equal_nan=True)
    assert np.array_equal(runs[True][0].steps, runs[False][0].steps, equal_nan=True)


SENTINEL = -7.25e301


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("changes", [
    {},                                                        # ideal sensing, every step
    {"sensing.preset": "realistic", "record_every": 7,         # sampled, noisy, 2 kHz control
     "controller.kind": "pi-ad"},
    {"controller.kind": "open-loop", "controller.speed.kind": "constant",
     "controller.speed.speed_rpm": 300.0, "reference.kind": "none"},   # no reference
    {"fidelity": "full", "controller.kind": "pi-ad", "controller.period_s": 3e-4},
])
def test_the_loop_writes_every_cell_of_its_result(compiled: bool, changes: dict[str, Any],
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The result arrays are allocated uninitialised (twin.simulation.blocks.allocate): filled with
    a sentinel instead, no cell of a finished run still holds it, in either loop and every
    recording layout."""
    from twin.simulation import blocks
    monkeypatch.setattr(blocks, "allocate", lambda shape: np.full(shape, SENTINEL))
    scn = scenario.with_changes(scenario.load("simple-sine-f1"), {"duration_s": 0.2, **changes})
    if not compiled:                                           # the Python loop
        ctl_type = type(assembly.build_controller(scn))
        monkeypatch.setattr(ctl_type, "kernel", lambda self, times: None)
    result, _ = assembly.execute(scn, keep_steps=True)
    assert result.steps is not None and len(result.steps) == 2000
    assert not (result.data == SENTINEL).any() and not (result.steps == SENTINEL).any()


def test_the_entry_cache_keys_what_numba_types() -> None:
    """twin.core.jit.entry keys its cache by what decides numba's type (dtype, dimensions,
    layout, writability; a tuple's items; a cfunc's signature): the cached entry point is the
    one numba's own typing finds, and arrays numba types differently get different keys."""
    import numba

    from twin.core import jit
    a = np.zeros((4, 3))
    ro = a.copy()
    ro.setflags(write=False)
    keys = {jit._type_key(x) for x in (a, a[:, 0], a.T, ro, np.zeros(3), np.zeros(3, np.int64))}
    assert len(keys) == 6
    assert len({numba.typeof(x) for x in (a, a[:, 0], a.T, ro, np.zeros(3),
                                           np.zeros(3, np.int64))}) == 6
    plant = Plant()
    args = (*plant.hot_args(), 0.0, np.zeros(1), np.zeros(1), 0, 1, 0, np.zeros(43),
            np.zeros((1, 11)), np.zeros((1, 46)), 0, 1, 3)
    from twin.physics.coupling import advance
    first = jit.entry(advance, *args)
    sig = tuple(numba.typeof(x) for x in args)
    assert jit.entry(advance, *args) is first is advance.overloads[sig].entry_point
    flat = (1.0, 2, True, np.float64(3.0))      # plain scalars: keyed by their types alone
    assert jit._type_key(flat) == (tuple, float, int, bool, np.float64)
    assert jit._type_key((1.0, 2.0, True, 3.0)) != jit._type_key(flat)
    assert jit._type_key((1.0, np.zeros(2))) == (tuple, float, jit._type_key(np.zeros(2)))
    with pytest.raises(TypeError):
        jit._type_key(object())


def _write_through_borrowed(a: Any, b: Any) -> Any:
    va, vb = jit.borrowed(a), jit.borrowed(b)
    va[1] = 5.0
    vb[1, 2] = 7.0
    return va.shape[0], vb.shape[1], vb.strides[0], va[0] + vb[0, 1]


def test_a_borrowed_view_is_the_array_itself() -> None:
    """twin.core.jit.borrowed (the compiled loop's arrays without reference counting): the view
    reads and writes the array's own memory with its shape and strides, 1-D and 2-D, also when
    the 2-D array is a transposed (non-contiguous) one."""
    f = jit.njit(_write_through_borrowed)
    a, b = np.array([1.0, 2.0, 3.0]), np.arange(12.0).reshape(3, 4)
    assert f(a, b) == (3, 4, 32, 2.0)
    assert a.tolist() == [1.0, 5.0, 3.0] and b[1, 2] == 7.0
    t = np.arange(12.0).reshape(4, 3).T
    assert f(a, t) == (3, 4, 8, 4.0)
    assert t[1, 2] == 7.0 and t.base is not None
