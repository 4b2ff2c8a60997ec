"""Equilibrium branches, Hopf points and folds against figures 4.7, 4.9, 5.3, 5.16."""

import numpy as np
import pytest

from drill_sim import load_parameters
from drill_sim.equilibria.branches import (
    BranchError,
    dvoltage_dspeed,
    equilibrium_states,
    parameter_branches,
    voltage_branches,
    voltage_of_speed,
)
from drill_sim.equilibria.points import equilibria


def _hopf(analysis):
    return [e for evs in analysis.events for e in evs if e.type == "hopf"]


def _viscous(dm):
    return load_parameters("full", {"friction_law": "coulomb_viscous", "T_sl": 0.0,
                                    "T_sla": 0.0, "added_mass": dm})


def test_voltage_of_speed_inverts_the_equilibrium_equation(full_params):
    for u in (0.5, 3.0, 9.0):
        (eq,) = equilibria(full_params, u)
        assert voltage_of_speed(full_params, eq.omega) == pytest.approx(u, abs=1e-12)
        X = equilibrium_states(full_params, [eq.omega])[0]
        assert X[1] == pytest.approx(eq.alpha) and X[2] == pytest.approx(eq.x)
    w = np.array([0.3, 4.0, 15.0])
    h = 1e-6
    fd = (voltage_of_speed(full_params, w + h) - voltage_of_speed(full_params, w - h)) / (2 * h)
    assert np.allclose(dvoltage_dspeed(full_params, w), fd, rtol=1e-6)


def test_torsional_hopf_points_b_and_c_of_figure_4_9(torsional_params):
    an = voltage_branches(torsional_params, (0.0, 5.0))
    hopf = _hopf(an)
    assert [round(h.p, 3) for h in hopf] == [0.185, 1.685]
    B, C = hopf
    assert B.p == pytest.approx(0.1849, rel=2e-3) and C.p == pytest.approx(1.6865, rel=2e-3)
    # located to 1e-6 V: the critical pair is on the imaginary axis there
    for h in hopf:
        crit = h.eigenvalues[np.argmax(h.eigenvalues.imag)]
        assert abs(crit.real) < 1e-8
        assert h.hopf.subtype == "subcritical"           # p1 and p3 are unstable (4.2.2)
        assert h.data["period"] == pytest.approx(2 * np.pi / crit.imag)
        assert h.hopf.q.shape == (4,) and h.hopf.q[0] == 0
    # the rig rests for u <= u_Ep (4.14), one rotating equilibrium above (4.8)
    assert an.stuck == (0.0, pytest.approx(torsional_params.u_Ep))
    assert len(an.curves) == 1 and not any(e.type == "fold" for e in an.events[0])


def test_located_hopf_voltage_is_converged_to_1e6(torsional_params):
    coarse = _hopf(voltage_branches(torsional_params, (0.0, 5.0), n=300))
    fine = _hopf(voltage_branches(torsional_params, (0.0, 5.0), n=3000))
    assert np.allclose([h.p for h in coarse], [h.p for h in fine], atol=1e-7)


def test_full_model_friction_and_coupling_hopf_points(full_params):
    hopf = _hopf(voltage_branches(full_params, (0.0, 12.0)))
    assert len(hopf) == 4                                         # B, C, F, G (figure 5.3)
    B, C, F, G = hopf
    assert B.p == pytest.approx(0.1849, rel=2e-3) and C.p == pytest.approx(1.6865, rel=2e-3)
    assert 8.6 < F.p < 8.76 < G.p                                 # p4 exists at 8.76 V
    assert [h.hopf.subtype for h in hopf] == ["subcritical", "subcritical", "supercritical",
                                              "subcritical"]


def test_viscous_unbalance_5_kg_has_multiple_equilibria_and_an_unstable_window():
    """Figure 5.16, dm = 5 kg: the lower branch loses stability at A' (thesis 13.1865 V),
    folds back, and the upper branch is stable only above B' (thesis 14.741 V); between
    A' and B' every equilibrium is unstable."""
    p = _viscous(5.0)
    an = voltage_branches(p, (0.0, 17.0))
    hopf = _hopf(an)
    folds = [e for e in an.events[0] if e.type == "fold"]
    A, B = hopf
    assert A.p == pytest.approx(13.1865, rel=1e-2) and B.p == pytest.approx(14.741, rel=1e-2)
    assert B.hopf.subtype == "subcritical"
    assert len(folds) == 2 and folds[1].p < folds[0].p             # an S: 3 equilibria
    assert len(equilibria(p, 12.0)) == 3
    c = an.curves[0]
    window = (c.p > A.p + 1e-3) & (c.p < B.p - 1e-3)
    assert window.any() and not c.stable[window].any()
    between = 0.5 * (A.p + B.p)
    for eq in equilibria(p, between):
        X = equilibrium_states(p, [eq.omega])
        from drill_sim import make_model
        from drill_sim.equilibria.stability import spectrum
        assert not spectrum(make_model(p), X, between).stable[0]


def test_viscous_unbalance_7_kg_has_no_unstable_window():
    """Figure 5.16, dm = 7 kg: B'' (thesis 14.5113 V) lies below A'' (16.2907 V), both
    subcritical, so a stable equilibrium exists at every voltage."""
    p = _viscous(7.0)
    an = voltage_branches(p, (0.0, 17.0))
    A, B = _hopf(an)
    assert A.p == pytest.approx(16.2907, rel=1e-2) and B.p == pytest.approx(14.5113, rel=1e-2)
    assert B.p < A.p
    assert A.hopf.subtype == B.hopf.subtype == "subcritical"
    c = an.curves[0]
    for u in np.linspace(1.0, 17.0, 33):
        # some stable equilibrium close to every u
        assert np.any(c.stable & (np.abs(c.p - u) < 0.05))


def test_continuation_in_another_parameter_finds_the_same_hopf_point(torsional_params):
    """At u = 1 V, lowering T_sl shifts the Hopf point C (4.30), (4.34): continuing in T_sl
    at the voltage of C crosses it exactly at the nominal T_sl."""
    C = _hopf(voltage_branches(torsional_params, (0.0, 5.0)))[1]
    an = parameter_branches(torsional_params, "T_cl", (0.03, 0.06), C.p)
    hopf = _hopf(an)
    assert any(abs(h.p - torsional_params.T_cl) < 1e-6 for h in hopf)


def test_added_mass_continuation_at_fixed_voltage(full_params):
    an = parameter_branches(full_params, "added_mass", (0.0, 2.0), 3.0)
    c = an.curves[0]
    assert c.p.min() == pytest.approx(0.0, abs=1e-9) and c.p.max() == pytest.approx(2.0, abs=1e-6)
    assert np.all(np.diff(c.r) > 0)                 # more unbalance, larger whirl (figure 5.14)


def test_bad_parameter_names_are_refused_with_the_valid_ones(torsional_params):
    with pytest.raises(BranchError, match="unknown continuation parameter 'k_thetaa'.*k_theta"):
        parameter_branches(torsional_params, "k_thetaa", (0.05, 0.1), 1.0)
    with pytest.raises(BranchError, match="must be > 0"):
        parameter_branches(torsional_params, "k_theta", (-1.0, 0.1), 1.0)


def test_reverse_rotation_has_its_own_hopf_points(torsional_params):
    """(4.9)-(4.11): below u_En the discs turn backwards; the asymmetric upper friction
    (dT_su, db_u) moves the mirrored Hopf points slightly."""
    an = voltage_branches(torsional_params, (-3.0, 3.0))
    neg = sorted(h.p for h in _hopf(an) if h.omega_eq < 0)
    pos = sorted(h.p for h in _hopf(an) if h.omega_eq > 0)
    assert len(neg) == len(pos) == 2
    assert neg[1] == pytest.approx(-pos[0], rel=0.03) and neg[0] == pytest.approx(-pos[1],
                                                                                 rel=0.03)
    assert an.stuck == (pytest.approx(torsional_params.u_En), pytest.approx(torsional_params.u_Ep))


def test_parameter_branch_is_traced_in_fixed_arclength_steps_on_the_equilibrium_curve(
        torsional_params):
    """The engine's trace (drill_sim.continuation): each sample solves (5.3) at the fixed
    voltage; k_theta does not move omega_eq (4.5), so the curve is straight and the steps
    are exactly ds of the range, the last one ends on the range's edge; max_points caps
    the steps."""
    an = parameter_branches(torsional_params, "k_theta", (0.05, 0.12), 3.0, ds=0.02)
    (c,) = an.curves
    for p, w in zip(c.p, c.omega, strict=True):
        prm = torsional_params.replace(k_theta=float(p))
        assert float(voltage_of_speed(prm, w)) == pytest.approx(3.0, abs=1e-11)
    steps = np.diff(c.p)
    assert steps[:-1] == pytest.approx(np.full(len(steps) - 1, 0.02 * 0.07), rel=1e-9)
    assert 0 < steps[-1] <= 0.02 * 0.07 and c.p[-1] == pytest.approx(0.12, abs=1e-14)
    capped = parameter_branches(torsional_params, "k_theta", (0.05, 0.12), 3.0, ds=0.02,
                                max_points=10)
    assert len(capped.curves[0].p) == 11
    assert capped.curves[0].p[-1] == pytest.approx(0.05 + 10 * 0.02 * 0.07, rel=1e-9)
