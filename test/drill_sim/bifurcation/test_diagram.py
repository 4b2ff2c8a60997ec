"""The assembled diagram (figure 4.9) and its JSON."""

import json

import numpy as np
import pytest

from drill_sim.bifurcation.diagram import DiagramError, compute_diagram


@pytest.fixture(scope="module")
def torsional_equilibria(torsional_params):
    return compute_diagram(torsional_params, "u", (0.0, 5.0), periodic=False)


def test_equilibrium_part_of_figure_4_9(torsional_equilibria, torsional_params):
    d = torsional_equilibria
    eq = [b for b in d.branches if b.kind == "equilibrium"]
    assert [b.label for b in eq] == ["e1", "e2", "e3", "e4"]
    # e1: the resting rig up to u_Ep; e2 stable, e3 unstable between B and C, e4 stable
    assert eq[0].points[-1].p == pytest.approx(torsional_params.u_Ep)
    assert [b.end for b in eq[1:]] == ["stable", "unstable", "stable"]
    B, C = d.hopf_points()
    assert (B.label, C.label) == ("B", "C")
    assert B.p == pytest.approx(0.1849, rel=2e-3) and C.p == pytest.approx(1.6865, rel=2e-3)
    assert B.subtype == C.subtype == "subcritical"
    assert B.branch == 1 and C.branch == 2
    assert d.markers["u_s1"] == pytest.approx(B.p, abs=1e-6)    # (4.30) is the Hopf point
    assert d.markers["u_s2"] == pytest.approx(C.p, abs=1e-6)


def test_json_layout(torsional_equilibria):
    doc = json.loads(json.dumps(torsional_equilibria.to_dict()))
    assert doc["parameter"] == "u" and doc["model"] == "torsional"
    for b in doc["branches"]:
        assert b["kind"] in ("equilibrium", "periodic")
        pt = b["points"][0]
        for key in ("u", "stable", "omega_l_max", "omega_l_min", "r_max", "r_min", "period",
                    "multipliers"):
            assert key in pt
    hopf = [x for x in doc["bifurcations"] if x["type"] == "hopf"]
    assert {"type", "u", "subtype", "branch", "label"} <= set(hopf[0])
    assert hopf[0]["period"] == pytest.approx(2 * np.pi / hopf[0]["omega"])
    # the critical eigenvector in the model's state order, theta_u padded with 0
    assert len(hopf[0]["eigenvector"]) == 4 and hopf[0]["eigenvector"][0] == [0.0, 0.0]


def test_stick_slip_branch_from_hopf_b(torsional_params):
    """Near B (section 4.2.2): p1 unstable without stick from B down to D, D a
    discontinuous fold at 0.1846 V, p2 stable with stick; a stick-slip orbit's multipliers
    include 1 and, from the stick phase, 0."""
    d = compute_diagram(torsional_params, "u", (0.1, 0.2))
    per = [b for b in d.branches if b.kind == "periodic"]
    p1, p2 = per[0], per[1]
    assert not any(pt.stable or pt.stick for pt in p1.points)
    assert all(pt.stable and pt.stick for pt in p2.points[2:])
    assert max(pt.p for pt in p1.points) <= d.hopf_points()[0].p + 1e-6
    (D,) = d.of_type("discontinuous_fold")
    assert D.label == "D" and D.p == pytest.approx(0.1846, rel=2e-3)
    mu = np.abs(p2.points[len(p2.points) // 2].multipliers)
    assert np.min(np.abs(mu - 1.0)) < 1e-4 and np.min(mu) < 1e-4
    assert all(pt.period > 4 for pt in p2.points)


def test_parameter_other_than_u_needs_a_voltage(torsional_params):
    with pytest.raises(DiagramError, match="needs a fixed --voltage"):
        compute_diagram(torsional_params, "T_sl", (0.2, 0.3), periodic=False)


def test_parameter_continuation_at_rest_gives_the_stuck_branch(torsional_params):
    d = compute_diagram(torsional_params, "T_sl", (0.2, 0.3), u=0.1, periodic=False)
    assert [b.label for b in d.branches] == ["e1"]
    assert any("rests" in m for m in d.messages)


def test_continuation_in_k_theta_keeps_the_speed(torsional_params):
    """(4.5): k_theta sets alpha_eq only, omega_eq does not move."""
    d = compute_diagram(torsional_params, "k_theta", (0.05, 0.12), u=3.0, periodic=False)
    w = np.concatenate([b.array("omega_l_max") for b in d.branches])
    assert np.ptp(w) < 1e-9 and w[0] == pytest.approx(5.2, rel=0.05)


def test_unstable_orbits_from_hopf_c_and_stable_stick_slip_beside_them(torsional_params):
    """Near C (figure 4.9(a)): the branch born at C (p3) is unstable and does not stick;
    the orbit simulated in the unstable window of e3 continues into the stable stick-slip
    branch p2, on both sides of C."""
    d = compute_diagram(torsional_params, "u", (1.6, 1.8))
    (C,) = d.hopf_points()
    assert C.label == "C"                         # letters of the whole diagram
    assert [b.label for b in d.branches if b.kind == "equilibrium"] == ["e3", "e4"]
    p3 = next(b for b in d.branches if b.origin == "hopf")
    p2 = next(b for b in d.branches if b.origin == "simulation")
    assert not any(pt.stable or pt.stick for pt in p3.points)
    assert all(pt.stable and pt.stick for pt in p2.points)
    assert p2.points[0].p == pytest.approx(1.6) and p2.points[-1].p == pytest.approx(1.8)
    assert min(pt.omega_l_max for pt in p2.points) > max(pt.omega_l_max for pt in p3.points)


def test_periodic_branch_in_another_parameter(torsional_params):
    """--parameter T_cl at 1.69 V: the Hopf point C met in T_cl starts an unstable orbit
    branch without stick, continued in T_cl (the same names as --set)."""
    d = compute_diagram(torsional_params, "T_cl", (0.03, 0.06), u=1.69, simulate=False)
    (H,) = d.hopf_points()
    assert H.parameter == "T_cl" and H.subtype == "subcritical" and 0.03 < H.p < 0.0473
    (p1,) = [b for b in d.branches if b.kind == "periodic"]
    assert p1.parameter == "T_cl" and p1.points[-1].p == pytest.approx(0.06)
    assert not any(pt.stable or pt.stick for pt in p1.points)
    assert d.to_dict()["bifurcations"][0]["T_cl"] == pytest.approx(H.p)


def test_two_worker_processes_give_the_same_diagram_and_time_each_start(torsional_params):
    """The periodic starts (here Hopf point C and the orbit simulated in e3's unstable
    window) run in a process pool and are merged in start order: the diagram is the
    serial one; each start's time, flow runs and outcome are recorded."""
    serial = compute_diagram(torsional_params, "u", (1.6, 1.8))
    pooled = compute_diagram(torsional_params, "u", (1.6, 1.8), workers=2)
    a, b = serial.to_dict(), pooled.to_dict()
    for key in ("branches", "bifurcations", "messages"):
        assert a[key] == b[key]
    jobs = pooled.settings["jobs"]
    assert [j["outcome"] for j in jobs] == ["computed", "computed"]
    assert all(j["seconds"] > 0 and j["runs"] > 10 for j in jobs)
    assert sum(j["branches"] for j in jobs) == 2
    with pytest.raises(DiagramError, match="workers 0"):
        compute_diagram(torsional_params, "u", (1.6, 1.8), workers=0)
