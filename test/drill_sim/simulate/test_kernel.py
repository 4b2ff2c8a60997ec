"""The compiled kernel: the same runs as the Python step loop, the equations written once,
the fallbacks and the cache folder (drill_sim.simulate.kernel, backend)."""

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from drill_sim.model import equations as eq
from drill_sim.model.friction import LowerFriction, register_law, unregister_law
from drill_sim.model.inputs import Hold, Kick, ReleaseLateral, Voltage, VoltageSchedule
from drill_sim.model.models import make_model
from drill_sim.simulate import backend
from drill_sim.simulate.simulator import PythonLoopSimulator, Simulator, simulate


class SmallBuffer(Simulator):
    kernel_buffer = 7


class PhaseByPhase(Simulator):
    """The kernel integrates the phases; the events between them are handled here."""

    compiled_events = False


class SmallReports(PhaseByPhase):
    """The kernel's event loop with its smallest report arrays and few rows per chunk:
    it hands back every few events and inside long phases."""

    compiled_events = True
    kernel_events = 4
    kernel_buffer = 7


def _new_process(monkeypatch, mode: str):
    """backend as a new process with DRILL_SIM_KERNEL=``mode`` finds it (no kernel decided
    yet); a generator that puts the state back after the test."""
    monkeypatch.setenv(backend.MODE_VARIABLE, mode)
    saved = dict(backend._state)
    backend._state.pop("kernel", None)
    backend._state.pop("reason", None)
    yield
    backend._state.clear()
    backend._state.update(saved)


@pytest.fixture
def kernel(monkeypatch):
    """The kernel module, compiled now if its cache is cold."""
    for _ in _new_process(monkeypatch, "on"):
        k = backend.kernel()
        assert k is not None, backend.reason()
        yield k


def _events(result):
    return [(e.kind, e.t) for e in result.events]


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_kernel_and_python_loop_take_the_same_steps_and_find_the_same_events(
        kernel, config, torsional, full):
    """A schedule (steps up and down through stick-slip), a hold, a kick and, for the full
    model, the release of the lateral constraints: every event kind of both discs."""
    model = torsional if config == "torsional" else full
    sched = VoltageSchedule(np.array([0.0, 4.0, 9.0, 13.0]), np.array([3.0, -2.5, 1.0, 3.5]))
    perts = [Hold(2.0, 0.5), Kick(6.0, 3.0)]
    if config == "full":
        perts.append(ReleaseLateral(1.0))
    fast = simulate(model, 18.0, sched, perturbations=perts)
    slow = simulate(model, 18.0, sched, perturbations=perts, simulator_class=PythonLoopSimulator)
    assert fast.simulator.backend == "kernel"
    assert slow.simulator.backend.startswith("python")
    assert fast.simulator.n_steps == slow.simulator.n_steps
    assert fast.simulator.n_rejected == slow.simulator.n_rejected
    ef, es = _events(fast), _events(slow)
    assert [k for k, _ in ef] == [k for k, _ in es]
    assert len({k for k, _ in ef}) >= 5
    assert np.allclose([t for _, t in ef], [t for _, t in es], rtol=0, atol=1e-9)
    t = np.linspace(0.0, 18.0, 3601)
    a, b = fast.sample(t), slow.sample(t)
    assert np.allclose(a.states, b.states, rtol=1e-9, atol=1e-10)
    assert np.array_equal(a.stick_lower, b.stick_lower)


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_a_phase_longer_than_the_step_buffer_continues_where_it_stopped(kernel, config,
                                                                      torsional, full):
    """Phases of more steps than the kernel's buffer holds are handed over in parts; the
    step-size control (RK45's uses the previous error too) goes on as if nothing happened."""
    model = torsional if config == "torsional" else full
    runs = [simulate(model, 30.0, 3.0, simulator_class=cls)
            for cls in (SmallBuffer, PythonLoopSimulator)]
    (a, b) = runs
    assert a.simulator.n_steps == b.simulator.n_steps > 100
    assert a.simulator.n_rejected == b.simulator.n_rejected
    t = np.linspace(0.0, 30.0, 601)
    assert np.allclose(a.sample(t).states, b.sample(t).states, rtol=1e-9, atol=1e-10)


def test_stopping_at_the_stick_onset_and_streaming_agree_with_the_python_loop(kernel, full):
    volt = Voltage.make(3.0, full.params.voltage_limit)
    results = []
    for cls in (Simulator, PythonLoopSimulator):
        sim = cls(full, keep_dense=False)
        sim.stop_events = frozenset({"stick_lower"})
        stops = []
        for _ in range(3):
            stops.append(sim.advance(60.0, volt).t)
        results.append((stops, sim.y.copy()))
    (s1, y1), (s2, y2) = results
    assert np.allclose(s1, s2, rtol=0, atol=1e-9) and s1[2] > s1[1] > s1[0] > 0
    assert np.allclose(y1, y2, rtol=1e-9, atol=1e-10)


def test_ticks_advanced_as_a_block_equal_ticks_advanced_one_by_one(kernel, torsional):
    volt = Voltage.make(3.0, torsional.params.voltage_limit)
    ticks = np.arange(1, 8001) * 1e-3
    one = Simulator(torsional, keep_dense=False)
    Y1 = np.array([(one.advance(t, volt), one.y.copy())[1] for t in ticks])
    block = Simulator(torsional, keep_dense=False)
    Y2, runs = block.advance_ticks(ticks, volt)
    assert np.allclose(Y1, Y2, rtol=1e-12, atol=1e-12)
    assert [e.kind for e in one.events] == [e.kind for e in block.events]
    assert len(runs) >= 3 and runs[0][0] == 0          # stick, slip, stick ... as runs
    modes = [m.s_l for _, m in runs]
    assert 0 in modes and 1 in modes


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_the_compiled_right_hand_side_is_the_models_in_every_mode(kernel, config, torsional,
                                                                  full):
    model = torsional if config == "torsional" else full
    rng = np.random.default_rng(3)
    mid = 0 if config == "torsional" else 1
    P, law = model.equation_parameters, model.lower
    out = np.empty(model.n)
    for _ in range(40):
        y = rng.normal(size=model.n) * model.state_scale() * 3
        u = float(rng.uniform(-5, 5))
        for s_u in (-1, 0, 1):
            for s_l in (-1, 0, 1):
                for fixed in ((True,) if mid == 0 else (True, False)):
                    kernel.rhs(mid, P, law.kernel_id, law.kernel_parameters(), y, u, s_u, s_l,
                               fixed, out)
                    want = model.rhs(y.tolist(), u, s_u, s_l, fixed)
                    assert np.allclose(out, want, rtol=1e-13, atol=1e-13)
                    acc = model.accelerations(y, u, s_u, s_l, fixed)
                    vec = model.accelerations([np.array([v]) for v in y], np.array([u]), s_u,
                                              s_l, fixed, xp=np)
                    assert np.allclose(vec.domega_l, acc.domega_l, rtol=1e-13, atol=1e-13)
                    assert np.allclose(vec.T_fl, acc.T_fl, rtol=1e-13, atol=1e-13)
                if s_u != 0:
                    T = kernel.holding(1, mid, P, y * np.where(
                        np.arange(model.n) == model.OMEGA_L, 0.0, 1.0), u, s_u, False)
                    y0 = y.copy()
                    y0[model.OMEGA_L] = 0.0
                    assert T == pytest.approx(model.lower_holding_torque(y0, u, s_u, False),
                                              rel=1e-13, abs=1e-13)


@pytest.mark.parametrize("law", ["stribeck", "coulomb", "coulomb_viscous", "neural"])
def test_every_registered_lower_law_has_a_compiled_form_equal_to_its_python_one(
        kernel, law, torsional_params):
    from dataclasses import replace
    params = replace(torsional_params, friction_law=law)
    if law == "neural":
        params = replace(params, nn_T=(0.2, -0.1), nn_w=(3.0, 0.5))
    lower = make_model(params).lower
    for w in (1e-4, 0.3, 2.0, 11.0):
        assert kernel.lower_magnitude(lower.kernel_id, lower.kernel_parameters(), w) == \
            pytest.approx(lower.magnitude(w, math), rel=1e-14)
        assert float(lower.magnitude(np.array([w]))[0]) == pytest.approx(
            eq.lower_magnitude(lower.kernel_id, lower.kernel_parameters(), w), rel=1e-14)


def test_a_law_without_compiled_form_runs_on_the_python_loop_with_a_note(kernel,
                                                                         torsional_params):
    from dataclasses import replace

    @register_law
    @dataclass(frozen=True)
    class Cubic(LowerFriction):
        name: ClassVar[str] = "test_cubic"
        reference: ClassVar[str] = "(test)"
        T_sl: float
        b_l: float

        @property
        def T_s(self):
            return self.T_sl

        def magnitude(self, w_abs, xp=np):
            return self.T_sl + self.b_l * w_abs ** 3

        def magnitude_slope(self, w_abs, xp=np):
            return 3 * self.b_l * w_abs ** 2

    try:
        model = make_model(replace(torsional_params, friction_law="test_cubic"))
        r = simulate(model, 10.0, 3.0)
        assert r.simulator.backend.startswith("python (lower friction law 'test_cubic'")
        assert any(e.kind == "slip_lower" for e in r.events)
    finally:
        unregister_law("lower", "test_cubic")


def test_the_cache_folder_is_per_kernel_version_and_falls_back_when_unwritable(
        monkeypatch, tmp_path):
    saved = dict(backend._state)
    try:
        backend._state.clear()
        monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba"))
        path = backend.cache_dir()
        assert path == tmp_path / "numba" / backend.source_hash() and path.is_dir()
        backend._state.clear()
        blocked = tmp_path / "file"
        blocked.write_text("")                        # a file: no folder can be made in it
        monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocked / "numba"))
        monkeypatch.setenv("XDG_CACHE_HOME", str(blocked / "cache"))
        path = backend.cache_dir()
        assert not str(path).startswith(str(blocked)) and path.name == backend.source_hash()
        backend._state.clear()
        monkeypatch.setenv(backend.MODE_VARIABLE, "off")
        assert backend.kernel() is None and "off" in backend.reason()
        monkeypatch.setenv(backend.MODE_VARIABLE, "fast")
        backend._state.clear()
        with pytest.raises(ValueError, match="DRILL_SIM_KERNEL='fast'"):
            backend.kernel()
    finally:
        backend._state.clear()
        backend._state.update(saved)


@pytest.fixture
def fresh_process(monkeypatch):
    """backend as a new process finds it, DRILL_SIM_KERNEL=auto."""
    yield from _new_process(monkeypatch, "auto")


def test_one_short_run_is_quicker_on_the_python_loop_a_long_one_on_the_kernel(fresh_process):
    """1000 s of the torsional model take some 0.2 s on the Python loop, less than loading
    numba (LOAD_S); 1000 s of the full model (about 1.2 s) do not, nor does any run once
    this process has loaded the kernel; asking decides nothing for the process."""
    assert backend.python_is_quicker("torsional", 1000.0)
    assert not backend.python_is_quicker("full", 1000.0)
    assert "kernel" not in backend._state
    backend._state["kernel"] = object()            # loaded already: nothing to save
    assert not backend.python_is_quicker("torsional", 1.0)


def test_python_is_quicker_only_in_auto_mode(fresh_process, monkeypatch):
    for mode in ("on", "off"):
        monkeypatch.setenv(backend.MODE_VARIABLE, mode)
        assert not backend.python_is_quicker("torsional", 1.0)


def test_the_python_loop_simulator_never_uses_the_kernel(kernel, torsional):
    r = simulate(torsional, 2.0, 3.0, simulator_class=PythonLoopSimulator)
    assert r.simulator.backend == "python (use_kernel is False)"


def _same_run(a, b) -> None:
    """Two simulators that took exactly the same steps, events, phases and dense output."""
    assert (a.n_steps, a.n_rejected, a.n_rhs) == (b.n_steps, b.n_rejected, b.n_rhs)
    assert a.events == b.events
    assert a.segments == b.segments
    assert all(np.array_equal(x, y) for x, y in zip(a.steps.arrays(), b.steps.arrays()))
    assert a.steps.closed_form() == b.steps.closed_form()
    assert a.t == b.t and np.array_equal(a.y, b.y) and a.mode is b.mode
    t = np.linspace(a.steps.span()[0], a.t, 2001)
    assert np.array_equal(a.sample(t)[0], b.sample(t)[0])


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_the_kernels_event_loop_takes_the_phases_and_events_of_the_loop_in_python(
        kernel, config, torsional, full):
    """kernel.run_events (stick/slip decisions, event records, closed-form stick phases
    in compiled code) against kernel.run_phase with the events handled in Python: the same
    run to the bit, at rest, in stick-slip, in reverse and under a schedule with a hold
    and a kick; also when it hands back every few events and inside phases."""
    model = torsional if config == "torsional" else full
    sched = VoltageSchedule(np.array([0.0, 4.0, 9.0, 13.0]), np.array([3.0, -2.5, 1.0, 3.5]))
    cases = [(60.0, u, ()) for u in (0.1, 1.5, 3.0, 6.0, -2.0)]
    cases.append((18.0, sched, (Hold(2.0, 0.5), Kick(6.0, 3.0))))
    for duration, voltage, perts in cases:
        base = simulate(model, duration, voltage, perturbations=perts,
                        simulator_class=PhaseByPhase).simulator
        assert base.backend == "kernel"
        for cls in (Simulator, SmallReports):
            _same_run(simulate(model, duration, voltage, perturbations=perts,
                               simulator_class=cls).simulator, base)


def test_the_kernels_event_loop_stops_at_a_stop_event_as_the_loop_in_python(
        kernel, torsional, full):
    """Stopping at every stick onset of the lower disc (a Poincare section): the same
    stops, states and runs."""
    for model in (torsional, full):
        volt = Voltage.make(3.0, model.params.voltage_limit)
        sims = [cls(model) for cls in (Simulator, SmallReports, PhaseByPhase)]
        for sim in sims:
            sim.stop_events = frozenset({"stick_lower"})
            stops = [sim.advance(60.0, volt) for _ in range(4)]
            assert [s.kind for s in stops] == ["stick_lower"] * 4
            assert sim.stopped is stops[-1] and sim.t == stops[-1].t
        _same_run(sims[0], sims[2])
        _same_run(sims[1], sims[2])


_HUGE_STATE = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))   # a runaway fails, not the machine
from drill_sim.model.inputs import Voltage
from drill_sim.model.models import make_model
from drill_sim.model.parameters import load_parameters
from drill_sim.simulate.simulator import PythonLoopSimulator, SimulationError, Simulator

class PhaseByPhase(Simulator):
    compiled_events = False

for config in ("torsional", "full"):
    model = make_model(load_parameters(config))
    y0 = model.rest_state()
    y0[model.OMEGA_L] = 1e200
    for cls in (Simulator, PhaseByPhase, PythonLoopSimulator):
        sim = cls(model, y0=y0)
        try:
            sim.advance(10.0, Voltage.make(3.0, model.params.voltage_limit))
            print(config, cls.__name__, "no error")
        except SimulationError as exc:
            print(config, cls.__name__, sim.backend, "|", exc)
"""


def test_a_state_too_large_to_step_ends_in_an_error_naming_it_on_every_path(run_bounded):
    """omega_l = 1e200 rad/s: the first step size is 0 (its estimate overflows). Each path
    ends at once with a SimulationError that names the state, instead of stepping on the
    spot until the memory is gone (the kernel's paths) or an OverflowError (Python's)."""
    import os
    import sys

    env = dict(os.environ, DRILL_SIM_KERNEL="on")
    code, out = run_bounded([sys.executable, "-c", _HUGE_STATE], env, 180)
    assert code == 0, out
    lines = [line for line in out.splitlines() if "|" in line]
    assert len(lines) == 6, out
    for line in lines:
        assert ("step size underflow at t = 0.0 s" in line
                or "arithmetic overflow at t = 0.0 s" in line), line
        assert "1e+200" in line, line
    assert sum(" kernel |" in line for line in lines) == 4, out
