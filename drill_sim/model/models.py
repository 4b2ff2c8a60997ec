"""The two rig models: torsional (4.1) and torsional + lateral (5.1).

Both are written with the lower-disc speed omega_l = omega_u + d(alpha)/dt as
a state instead of d(alpha)/dt (equivalent, docs/model.md), plus theta_u so the
encoders can be simulated:

* :class:`TorsionalModel` (4.1), state ``[theta_u, alpha, omega_u, omega_l]``::

      J_u  d(omega_u)/dt = k_m u + k_theta alpha - T_fu(omega_u)
      J_A  d(omega_l)/dt = -k_theta alpha - T_fl(omega_l)
      d(alpha)/dt = omega_l - omega_u

* :class:`FullModel` (5.1) in the frame co-rotating with the upper disc,
  state ``[theta_u, alpha, x, y, omega_u, omega_l, xdot, ydot]``. The first
  equation of (5.1) gives d(omega_u)/dt alone; the other three are linear in
  (xddot, yddot, d(omega_l)/dt) with the symmetric mass matrix::

      [[M, 0, -m_r e sin a], [0, M, m_r e cos a], [-m_r e sin a, m_r e cos a, J_C + m_r e^2]]

  (M = m_r + m_t), solved in closed form. With the x/y constraints fixed the
  lateral states are held at 0 and the lower equation becomes the torsional
  one with J = J_C + m_r e^2 (= J_A by (3.23)).

A *mode* says which discs stick: ``s_u``/``s_l`` are +1/-1 (slipping with
that sign) or 0 (stuck: the speed is exactly 0 and the friction torque is
the holding torque, the unknown of the constrained dynamics, docs/thesis-reading.md).
``fixed`` says whether the lateral constraints are locked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drill_sim.model import equations as eq
from drill_sim.model.friction import (
    BearingFriction,
    LowerFriction,
    UpperFriction,
    bearing_friction,
    lower_friction,
    upper_friction,
)
from drill_sim.model.parameters import RigParameters


def _eqs(xp):
    """The equations for floats (xp = math) or arrays (xp = numpy)."""
    return eq if xp is math else eq.vectorised


@dataclass(frozen=True)
class Accelerations:
    """Right-hand side pieces at one state (or arrays of states), SI units."""

    domega_u: object   # rad/s^2
    domega_l: object   # rad/s^2
    xddot: object      # m/s^2 (0 for the torsional model)
    yddot: object
    T_fu: object       # N m, upper friction (holding torque when stuck)
    T_fl: object       # N m, lower friction (holding torque when stuck)


class RigModel:
    """Common part of both models: parameters, friction laws, holding torques."""

    name = "rig"
    closed_form_stick = False   # lower-stick phases solved exactly (drill_sim.simulate.stick_phase)
    state_names: tuple[str, ...] = ()
    has_lateral = False
    THETA_U = 0
    ALPHA = 1

    def __init__(self, params: RigParameters):
        self.params = params
        self.upper: UpperFriction = upper_friction(params)
        self.lower: LowerFriction = lower_friction(params)
        self.bearing: BearingFriction = bearing_friction(params)
        self.n = len(self.state_names)
        #: the parameter array of drill_sim.model.equations (as a list for scalar Python)
        self.equation_parameters = eq.model_parameters(self)
        self._P = self.equation_parameters.tolist()
        self._mag = self.lower.magnitude

    # -- upper disc: independent of the lower disc in both models (first eq. of 4.1/5.1)
    def upper_holding_torque(self, alpha, u):
        """Friction torque that keeps omega_u = 0: k_m u + k_theta alpha (N m)."""
        return eq.upper_acc(self._P, alpha, 0.0, u, 0)[1]

    def upper_acceleration(self, alpha, omega_u, u, s_u, xp=math):
        """d(omega_u)/dt and T_fu for upper mode s_u."""
        return _eqs(xp).upper_acc(self._P, alpha, omega_u, u, s_u)

    def lower_slip_torque(self, omega_l, s_l, xp=math):
        """T_fl on the slip branch of sign s_l (N m); 0 for s_l = 0."""
        if s_l == 0:
            return 0.0 * omega_l
        return s_l * self._mag(s_l * omega_l, xp)

    def state_scale(self) -> np.ndarray:
        """Typical magnitude of each state, used to scale absolute tolerances."""
        raise NotImplementedError  # pragma: no cover

    def rest_state(self) -> np.ndarray:
        return np.zeros(self.n)


class TorsionalModel(RigModel):
    """Model (4.1): lower disc laterally fixed; 4 states."""

    name = "torsional"
    closed_form_stick = True
    state_names = ("theta_u", "alpha", "omega_u", "omega_l")
    OMEGA_U = 2
    OMEGA_L = 3

    def accelerations(self, y, u, s_u, s_l, fixed=True, xp=math) -> Accelerations:
        """All accelerations and friction torques in mode (s_u, s_l); y is the state
        (a length-4 sequence; its entries may be arrays when xp is numpy)."""
        dwu, dwl, T_fu, T_fl = _eqs(xp).torsional_acc(
            self._P, y[1], y[2], y[3], u, s_u, s_l, self.lower_slip_torque(y[3], s_l, xp))
        zero = 0.0 * y[3]
        return Accelerations(dwu, dwl, zero, zero, T_fu, T_fl)

    def lower_holding_torque(self, y, u, s_u, fixed=True, xp=math):
        """Friction torque that keeps omega_l = 0: -k_theta alpha (N m)."""
        return _eqs(xp).torsional_acc(self._P, y[1], y[2], y[3], u, s_u, 0, 0.0)[3]

    def rhs(self, y, u, s_u, s_l, fixed=True) -> tuple:
        """dy/dt in mode (s_u, s_l) (4.1), scalar path (y: float sequence)."""
        omega_u, omega_l = y[2], y[3]
        T = s_l * self._mag(s_l * omega_l, math) if s_l else 0.0
        dwu, dwl, _, _ = eq.torsional_acc(self._P, y[1], omega_u, omega_l, u, s_u, s_l, T)
        return (omega_u, omega_l - omega_u, dwu, dwl)

    def state_scale(self) -> np.ndarray:
        return np.array([1.0, 1.0, 1.0, 1.0])

    def velocity_jump_lower(self, y: np.ndarray, new_omega_l: float,
                            fixed: bool = True) -> np.ndarray:
        """State after an impulsive torque on the lower disc sets omega_l."""
        out = np.array(y, dtype=float)
        out[self.OMEGA_L] = new_omega_l
        return out

    def lateral(self, Y):
        """Co-rotating lateral position (x, y): zero for the torsional model."""
        z = np.zeros(Y.shape[0])
        return z, z


class FullModel(RigModel):
    """Model (5.1): torsional + lateral, co-rotating frame; 8 states."""

    name = "full"
    has_lateral = True
    state_names = ("theta_u", "alpha", "x", "y", "omega_u", "omega_l", "xdot", "ydot")
    X, Y, OMEGA_U, OMEGA_L, XDOT, YDOT = 2, 3, 4, 5, 6, 7
    LATERAL = (2, 3, 6, 7)

    def __init__(self, params: RigParameters):
        super().__init__(params)
        P = self.equation_parameters
        self._M, self._eps, self._J = P[eq.M_TOT], P[eq.EPS], P[eq.J_LOW]

    def _acc(self, y, u, s_u, s_l, fixed, xp):
        """(domega_u, domega_l, xddot, yddot, T_fu, T_fl) of (5.1) (equations.full_acc)."""
        T = self.lower_slip_torque(y[5], s_l, xp) if s_l else 0.0
        return _eqs(xp).full_acc(self._P, y[1], y[2], y[3], y[4], y[5], y[6], y[7], u, s_u,
                                 s_l, fixed, T)

    def accelerations(self, y, u, s_u, s_l, fixed=False, xp=math) -> Accelerations:
        return Accelerations(*self._acc(y, u, s_u, s_l, fixed, xp))

    def lower_holding_torque(self, y, u, s_u, fixed=False, xp=math):
        """Friction torque that keeps omega_l = 0, from the mass-matrix system with
        T_fl as unknown and d(omega_l)/dt = 0 as extra equation (docs/simulation.md)."""
        return self._acc(y, u, s_u, 0, fixed, xp)[5]

    def rhs(self, y, u, s_u, s_l, fixed=False) -> tuple:
        """dy/dt in mode (s_u, s_l, fixed) (5.1), scalar path (y: float sequence)."""
        dwu, dwl, xdd, ydd, _, _ = self._acc(y, u, s_u, s_l, fixed, math)
        wu, wl = y[4], y[5]
        if fixed:
            return (wu, wl - wu, 0.0, 0.0, dwu, dwl, 0.0, 0.0)
        return (wu, wl - wu, y[6], y[7], dwu, dwl, xdd, ydd)

    def state_scale(self) -> np.ndarray:
        return np.array([1.0, 1.0, 1e-3, 1e-3, 1.0, 1.0, 1e-2, 1e-2])

    def lateral(self, Y):
        return Y[:, self.X], Y[:, self.Y]

    # -- impulsive velocity maps (perturbations, fixing the constraints) ----------
    def velocity_jump_lower(self, y: np.ndarray, new_omega_l: float,
                            fixed: bool = False) -> np.ndarray:
        """State after an impulsive torque on the lower disc sets omega_l.

        The impulse P enters only the lower equation of (5.1): the mass matrix
        gives M dxdot - m_r e sin(a) dw = 0, M dydot + m_r e cos(a) dw = 0, so
        the lateral velocities change with omega_l; omega_u does not.
        """
        out = np.array(y, dtype=float)
        dw = new_omega_l - out[self.OMEGA_L]
        out[self.OMEGA_L] = new_omega_l
        if not fixed:
            s, c = math.sin(out[self.ALPHA]), math.cos(out[self.ALPHA])
            out[self.XDOT] += self._eps * s * dw / self._M
            out[self.YDOT] -= self._eps * c * dw / self._M
        return out

    def fix_lateral(self, y: np.ndarray) -> np.ndarray:
        """State right after the x/y constraints lock: the disc is re-centred
        (x = y = 0) and an impulse on the lateral coordinates stops it; through
        the mass matrix that impulse changes omega_l by
        m_r e (sin(a) xdot - cos(a) ydot) / (J_C + m_r e^2)."""
        out = np.array(y, dtype=float)
        s, c = math.sin(out[self.ALPHA]), math.cos(out[self.ALPHA])
        xd, yd = out[self.XDOT], out[self.YDOT]
        if out[self.OMEGA_L] != 0.0:
            out[self.OMEGA_L] += self._eps * (s * xd - c * yd) / self._J
        out[[self.X, self.Y, self.XDOT, self.YDOT]] = 0.0
        return out


def make_model(params: RigParameters) -> RigModel:
    """The model selected by ``params.model``."""
    if params.model == "full":
        return FullModel(params)
    return TorsionalModel(params)
