"""Reference integrator: the same event-driven scheme on ``scipy.integrate.solve_ivp``.

Each phase of constant mode is one ``solve_ivp`` call (DOP853 by default)
with terminal events for the mode's switching surfaces; the mode logic,
perturbations and outputs are those of :class:`drill_sim.simulate.simulator.Simulator`.
It is the accuracy reference of the fast integrator (run at rtol 1e-10) and
the speed baseline of ``bench/``: what one would write with scipy alone.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from drill_sim.simulate.simulator import SimulationResult, Simulator, simulate


class ReferenceSimulator(Simulator):
    """:class:`Simulator` whose phases are integrated by ``solve_ivp``."""

    def __init__(self, *args, method: str = "DOP853", **kwargs):
        super().__init__(*args, **kwargs)
        self.ivp_method = method
        self._solutions: list = []   # (t0, t1, OdeSolution or constant state, segment index)

    def _phase(self, t_end: float, voltage):
        fun0 = self._phase_function(voltage)

        def fun(t, y):
            return fun0(t, y.tolist())

        t, y = self.t, self.y
        self._open_segment(voltage)
        seg = len(self.segments) - 1
        if voltage.kind == "constant" and not np.any(fun(t, np.asarray(y))):
            self._solutions.append((t, t_end, y.copy(), seg))
            self.t = t_end
            self._close_segment()
            return None
        events, meta = [], []      # solve_ivp event functions; (event, detail) of each
        for ev in self._event_checks(voltage):
            if ev.kind == "stick":
                for bound, sign in ((ev.hi, 1), (ev.lo, -1)):
                    def g(t, y, b=bound, sg=sign, c=ev.contact):
                        return sg * (b - c.holding(y, voltage.value(t)))
                    g.terminal, g.direction = True, -1
                    events.append(g)
                    meta.append((ev, sign))
            else:
                # speed and user events; every user crossing ends the solve_ivp call so
                # that it is recorded in order (the phase then continues)
                def g(t, y, ev=ev):
                    return ev(t, y)
                g.terminal, g.direction = True, ev.direction
                events.append(g)
                meta.append((ev, 0))
        sol = solve_ivp(fun, (t, t_end), y, method=self.ivp_method, rtol=self.rtol, atol=self.atol,
                        max_step=self.max_step, events=events or None, dense_output=True)
        if sol.status < 0:
            from drill_sim.simulate.simulator import SimulationError
            raise SimulationError(f"solve_ivp failed at t = {sol.t[-1]!r}: {sol.message}")
        self.n_steps += sol.t.size - 1
        self.n_rhs += sol.nfev
        t_stop = float(sol.t[-1])
        self._solutions.append((t, t_stop, sol.sol, seg))
        if sol.status == 1:
            hits = [(float(te[0]), k) for k, te in enumerate(sol.t_events) if te.size]
            t_ev, k = min(hits)
            ev, detail = meta[k]
            if ev.kind != "speed":
                # step to the far side of the crossing, as the fast integrator does
                g = events[k]
                side, t_far = 1.0, t_stop
                if ev.kind == "user":
                    # +1 rising, -1 falling: the sign of g just before the event, reversed
                    t_prev = float(sol.t[-2]) if sol.t.size > 1 else t
                    side = 1.0 if g(t_prev, sol.sol(t_prev)) > 0 else -1.0
                    detail = -side
                    # solve_ivp ends the run at its root; the far side may lie just past it,
                    # on the last step's interpolant (else the next call finds it again)
                    t_far = t_stop + 1e3 * self.event_tol
                dt = self.event_tol
                while side * g(t_ev, sol.sol(t_ev)) > 0 and t_ev < t_far:
                    t_ev = min(t_far, t_ev + dt)
                    dt *= 2
            self.t, self.y = t_ev, np.array(sol.sol(t_ev), dtype=float)
            self._close_segment()
            return (t_ev, ev, detail)
        self.t, self.y = t_end, np.array(sol.y[:, -1], dtype=float)
        self._close_segment()
        return None

    def sample(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        starts = np.array([s[0] for s in self._solutions])
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(starts) - 1)
        Y = np.empty((t.size, self.n))
        seg = np.empty(t.size, dtype=int)
        for j in np.unique(k):
            sel = k == j
            _, _, sol, sidx = self._solutions[j]
            Y[sel] = np.broadcast_to(sol, (sel.sum(), self.n)) if isinstance(
                sol, np.ndarray) else sol(t[sel]).T
            seg[sel] = sidx
        return Y, seg


def simulate_reference(model, duration, voltage=0.0, rtol: float = 1e-10, atol=None,
                       method: str = "DOP853", **kwargs) -> SimulationResult:
    """:func:`drill_sim.simulate.simulator.simulate` with phases integrated by ``solve_ivp``."""
    return simulate(model, duration, voltage, rtol=rtol, atol=atol,
                    simulator_class=lambda *a, **k: ReferenceSimulator(*a, method=method, **k),
                    **kwargs)
