"""The registry of bifurcation types: its checks, and the add-a-type recipe end to end."""

import json

import numpy as np
import pytest

from drill_sim.bifurcation.diagram import compute_diagram
from drill_sim.bifurcation.plot import _draw, plot_diagram
from drill_sim.continuation import bifurcation_types as types
from drill_sim.continuation.results import Bifurcation
from drill_sim.io.plotting import _pyplot


def test_the_rig_s_types_are_registered_with_their_test_functions_and_markers():
    assert types.names() == ("hopf", "fold", "period_doubling", "neimark_sacker",
                             "discontinuous_fold", "grazing")
    mu = {"nontrivial": np.array([-0.5, 0.9])}
    tests = types.periodic_tests(None, None, None, None, mu)
    # det(I + M) = (1 - 0.5)(1 + 0.9); bialternate product 0.9 * -0.5 - 1
    assert list(tests) == ["period_doubling", "neimark_sacker"]
    assert tests["period_doubling"] == pytest.approx(0.95)
    assert tests["neimark_sacker"] == pytest.approx(-1.45)
    assert np.isnan(types.periodic_tests(None, None, None, None,
                                         {"nontrivial": np.array([0.3])})["neimark_sacker"])
    assert types.marker_of("hopf") == ("o", "tab:red")
    assert types.marker_of("no_such_type") == ("o", "k")


class _Point:
    def __init__(self, nontrivial):
        self.data = {"nontrivial": np.asarray(nontrivial, complex)}


def test_recorders_keep_real_bifurcations_and_say_why_they_refuse_the_others():
    assert types.record_fields("fold", _Point([0.99, 0.2]), "u = 1 V") == {
        "multiplier": pytest.approx(0.99)}
    assert "u = 1 V without a multiplier near +1" in types.record_fields(
        "fold", _Point([0.5]), "u = 1 V")
    assert types.record_fields("period_doubling", _Point([-1.01]), "u = 1 V") == {
        "multiplier": pytest.approx(-1.01)}
    assert "not reported as a period doubling" in types.record_fields(
        "period_doubling", _Point([-0.3]), "u = 1 V")
    on_circle = np.exp(0.7j)
    assert types.record_fields("neimark_sacker", _Point([on_circle, on_circle.conjugate()]),
                               "") == {"angle": pytest.approx(0.7)}
    assert types.record_fields("neimark_sacker", _Point([2.0, 0.5]), "") is None
    assert types.record_fields("grazing", _Point([]), "") == {}


def test_unknown_and_duplicate_types_are_refused():
    with pytest.raises(ValueError, match="'flod' is not one of .*'fold'"):
        Bifurcation("flod", 1.0)
    with pytest.raises(ValueError, match="'fold' is registered already"):
        types.register(types.BifurcationType("fold", "", ("periodic",), ""))
    with pytest.raises(ValueError, match="kinds"):
        types.BifurcationType("x", "", ("limit_cycle",), "")
    with pytest.raises(ValueError, match="identifier"):
        types.BifurcationType("period level", "", ("periodic",), "")
    with pytest.raises(ValueError, match="'gone' is not one of"):
        types.unregister("gone")


LEVEL = 4.6   #: s: the period of p1 (from Hopf C, figure 4.9) grows through it near 1.74 V


def test_a_type_registered_in_one_place_is_detected_located_stored_and_drawn(
        torsional_params, tmp_path):
    """The recipe of docs/how-to-change.md: one register() call; the periodic branches
    evaluate its test function and locate its zero, the diagram labels it, the JSON
    carries it and the plot draws it with its marker."""
    kind = types.BifurcationType(
        "period_level", "the orbit's period crosses a given level", ("periodic",),
        "secant on the arclength for period - level", marker="*", color="tab:pink",
        prefix="T",
        test=lambda problem, X, J, info, data: problem.period_of(X, info) - LEVEL,
        record=lambda point, where: {"subtype": "level", "level": LEVEL})
    types.register(kind)
    try:
        d = compute_diagram(torsional_params, "u", (1.6, 1.8))
        (hit,) = d.of_type("period_level")
        p1 = d.branches[hit.branch]
        assert p1.label == "p1" and p1.origin == "hopf"
        # located: the orbit there has the level's period, between two branch points
        assert hit.data["period"] == pytest.approx(LEVEL, abs=1e-6)
        T = p1.array("period")
        k = int(np.flatnonzero(np.diff(np.sign(T - LEVEL)))[0])
        assert p1.points[k].p < hit.p < p1.points[k + 1].p
        assert hit.label == "T1"
        doc = json.loads(json.dumps(d.to_dict()))
        (entry,) = [b for b in doc["bifurcations"] if b["type"] == "period_level"]
        assert entry["u"] == pytest.approx(hit.p) and entry["subtype"] == "level"
        assert entry["branch"] == hit.branch and entry["level"] == LEVEL
        assert entry["kind"] == "periodic"
        plt = _pyplot()
        fig, ax = plt.subplots()
        _draw(d, (ax, None, None), "k", False)
        drawn = [ln for ln in ax.get_lines() if ln.get_marker() == "*"]
        plt.close(fig)
        assert len(drawn) == 1 and drawn[0].get_color() == "tab:pink"
        assert drawn[0].get_xdata()[0] == pytest.approx(hit.p)
        plot_diagram(d, tmp_path / "d.png")
        assert (tmp_path / "d.png").stat().st_size > 10000
    finally:
        types.unregister("period_level")
    assert "period_level" not in types.names()
    with pytest.raises(ValueError, match="period_level"):
        Bifurcation("period_level", 1.0)


SPEED = 3.0   #: rad/s: a level the equilibrium speed passes on e4 of figure 4.9


def _drawn(diagram, marker):
    plt = _pyplot()
    fig, ax = plt.subplots()
    _draw(diagram, (ax, None, None), "k", False)
    lines = [(ln.get_color(), float(ln.get_xdata()[0])) for ln in ax.get_lines()
             if ln.get_marker() == marker]
    plt.close(fig)
    return lines


def test_an_equilibrium_type_registered_in_one_place_is_found_on_both_kinds_of_curve(
        torsional_params):
    """A test on equilibrium curves (omega_eq - level): located by Brent on the voltage
    curves and on a curve traced in another parameter, in the JSON, drawn."""
    from drill_sim.equilibria.branches import voltage_of_speed

    kind = types.BifurcationType(
        "speed_level", "the equilibrium speed crosses a given level", ("equilibrium",),
        "Brent on the curve for omega_eq - level", marker="P", color="tab:cyan",
        prefix="W", curve_test=lambda c: c.omega - SPEED,
        record=lambda point, where: {"level": SPEED})
    types.register(kind)
    try:
        d = compute_diagram(torsional_params, "u", (0.0, 5.0), periodic=False)
        (hit,) = d.of_type("speed_level")
        assert hit.p == pytest.approx(float(voltage_of_speed(torsional_params, SPEED)),
                                      abs=1e-9)
        assert hit.data["omega_eq"] == pytest.approx(SPEED, abs=1e-9)
        assert hit.subtype == "equilibrium" and hit.label == "W1"
        entry = [b for b in json.loads(json.dumps(d.to_dict()))["bifurcations"]
                 if b["type"] == "speed_level"]
        assert entry[0]["level"] == SPEED and entry[0]["kind"] == "equilibrium"
        assert _drawn(d, "P") == [("tab:cyan", pytest.approx(hit.p))]
        # the same level in T_cl at the voltage found: crossed at the nominal T_cl
        d2 = compute_diagram(torsional_params, "T_cl", (0.03, 0.06), u=hit.p,
                             periodic=False)
        (hit2,) = d2.of_type("speed_level")
        assert hit2.p == pytest.approx(torsional_params.T_cl, abs=1e-8)
    finally:
        types.unregister("speed_level")
