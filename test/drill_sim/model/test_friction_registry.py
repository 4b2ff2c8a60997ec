"""The recipe "add a friction law": one class and one registration, for either disc.

Two test-only laws are registered in one place (the fixture) and then used through the
YAML loader, the simulator, the equilibria, the rig plant (the core object and the ROS
plant node), the estimator's parameter names and the ROS parameter descriptors; every
number checked is worked out by hand from the laws:

* lower ``test_plain_cv``: T_fl = (T_sl + b_l |w|) sgn(w), stick interval [-T_sl, T_sl];
* upper ``test_symmetric``: T_fu = (T_su + b_u |w|) sgn(w), stick interval [-T_su, T_su]
  (no asymmetry: dT_su and db_u are not read).

At a voltage u above the stick range both discs turn at the speed where the motor
torque meets both laws, k_m u = T_su + T_sl + (b_u + b_l) w.
"""

from dataclasses import dataclass

import numpy as np
import pytest

from drill_sim.equilibria.points import equilibrium, equilibrium_set
from drill_sim.identification.stages import LAW_NAMES
from drill_sim.model.friction import (
    CoulombFriction,
    LowerFriction,
    UpperFriction,
    law_names,
    lower_friction,
    register_law,
    unregister_law,
    upper_friction,
)
from drill_sim.model.models import make_model
from drill_sim.model.parameters import (
    ParameterError,
    load_parameters,
    to_yaml,
)
from drill_sim.simulate.simulator import simulate

U = 3.0   # V, well above the stick range


@dataclass(frozen=True)
class PlainCoulombViscous(LowerFriction):
    name = "test_plain_cv"
    reference = "(test law)"
    T_sl: float
    b_l: float

    @property
    def T_s(self):
        return self.T_sl

    def magnitude(self, w_abs, xp=np):
        return self.T_sl + self.b_l * w_abs

    def magnitude_slope(self, w_abs, xp=np):
        return self.b_l + 0.0 * w_abs


@dataclass(frozen=True)
class SymmetricUpper(UpperFriction):
    name = "test_symmetric"
    reference = "(test law)"
    T_su: float
    b_u: float

    def offset(self, s):
        return s * self.T_su

    def slope_of(self, s):
        return self.b_u


@pytest.fixture
def laws():
    """The two test laws registered (the one place), removed again afterwards."""
    register_law(PlainCoulombViscous)
    register_law(SymmetricUpper)
    yield
    unregister_law("lower", "test_plain_cv")
    unregister_law("upper", "test_symmetric")


@pytest.fixture
def params(laws, tmp_path):
    """The torsional config with both test laws, read from a YAML file; b_l raised so
    the torsional mode settles within a few seconds."""
    text = to_yaml(load_parameters("torsional").replace(b_l=0.05))
    path = tmp_path / "test_laws.yaml"
    path.write_text(text.replace("friction_law: stribeck", "friction_law: test_plain_cv")
                    .replace("upper_friction_law: asymmetric",
                             "upper_friction_law: test_symmetric"))
    return load_parameters(path)


def steady_speed(p, u):
    return (p.k_m * u - p.T_su - p.T_sl) / (p.b_u + p.b_l)


def test_the_yaml_file_selects_both_test_laws(params):
    assert (params.friction_law, params.upper_friction_law) == ("test_plain_cv",
                                                                 "test_symmetric")
    assert isinstance(lower_friction(params), PlainCoulombViscous)
    up = upper_friction(params)
    assert (up.lo, up.hi) == (-params.T_su, params.T_su)   # dT_su = -0.00575 not read
    # (4.7), (4.11) with the test laws' stick edges
    assert params.u_Ep == pytest.approx((0.37975 + 0.2781) / 4.3228, rel=1e-15)
    assert params.u_En == pytest.approx(-(0.37975 + 0.2781) / 4.3228, rel=1e-15)
    assert "test_plain_cv" in law_names("lower") and "test_symmetric" in law_names("upper")


def test_simulation_settles_at_the_speed_the_laws_imply(params):
    w = steady_speed(params, U)
    assert w == pytest.approx((4.3228 * 3.0 - 0.37975 - 0.2781) / (2.4245 + 0.05), rel=1e-15)
    assert w == pytest.approx(4.974965, abs=1e-6)
    # (the default laws would give 4.9942 rad/s; the integrator's tolerance leaves ~1e-5)
    tr = simulate(make_model(params), 60.0, U).sample([60.0])
    assert tr["omega_u"][0] == pytest.approx(w, rel=1e-5)
    assert tr["omega_l"][0] == pytest.approx(w, rel=1e-5)
    # twist carries the lower friction: k_theta alpha = -(T_sl + b_l w)
    assert tr["alpha"][0] == pytest.approx(-(params.T_sl + params.b_l * w) / params.k_theta,
                                           rel=1e-5)


def test_the_simulated_upper_disc_sticks_by_the_test_law_not_the_default(params):
    """k_m u between the default law's edge T_su + dT_su and the test law's T_su: the
    default law would slip, the test law holds the upper disc (exact zero speed)."""
    u = (params.T_su - 0.5 * abs(params.dT_su)) / params.k_m
    assert params.replace(upper_friction_law="asymmetric").T_su_pos < params.k_m * u
    t = np.linspace(0.0, 5.0, 51)
    tr = simulate(make_model(params), 5.0, u).sample(t)
    assert np.all(tr.states == 0.0) and np.all(tr.stick_upper)
    default = params.replace(upper_friction_law="asymmetric")
    assert simulate(make_model(default), 5.0, u).sample(t)["omega_u"][-1] > 0.0


def test_the_equilibria_are_the_hand_computed_ones(params):
    eq = equilibrium(params, U)
    assert eq.omega == pytest.approx(steady_speed(params, U), rel=1e-12)
    assert eq.alpha == pytest.approx(-(params.T_sl + params.b_l * eq.omega) / params.k_theta,
                                     rel=1e-12)
    u = 0.5 * params.u_Ep
    rest = equilibrium_set(params, u)
    kt = params.k_theta
    assert rest.alpha_max == pytest.approx((params.T_su - params.k_m * u) / kt, rel=1e-12)
    assert rest.alpha_min == pytest.approx(-params.T_sl / kt, rel=1e-12)


def test_the_rig_plant_turns_at_the_speed_the_laws_imply(params):
    """drill_sim.rig.RigPlant, what the plant node runs: the exact state after 60 s of
    ticks at U is the laws' steady speed."""
    from drill_sim.rig.plant import TRUE_STATE_NAMES, RigPlant

    plant = RigPlant(params, rate=100.0, command_timeout=0.0)
    plant.command(plant.t, U)
    samples = plant.advance(6000, true_state=True)
    last = dict(zip(TRUE_STATE_NAMES, samples.true_state[-1]))
    assert samples.t[-1] == pytest.approx(60.0) and samples.voltage[-1] == U
    assert last["omega_u"] == pytest.approx(steady_speed(params, U), rel=1e-5)
    assert last["omega_l"] == pytest.approx(steady_speed(params, U), rel=1e-5)


def test_the_plant_node_takes_the_test_laws_as_run_time_parameters(laws):
    """``ros2 param set /plant friction_law test_plain_cv`` (and the upper law) on a plant
    node built in this process: accepted, and the node's rig runs them."""
    rclpy = pytest.importorskip("rclpy")
    from rclpy.parameter import Parameter

    from drill_rig.nodes.plant import PlantNode

    rclpy.init(args=["test"])
    try:
        node = PlantNode(load_parameters("torsional"), {"sim_time": True})
        try:
            results = node.set_parameters([
                Parameter("friction_law", value="test_plain_cv"),
                Parameter("upper_friction_law", value="test_symmetric")])
            assert all(r.successful for r in results), [r.reason for r in results]
            assert isinstance(lower_friction(node.rig.params), PlainCoulombViscous)
            assert isinstance(upper_friction(node.rig.params), SymmetricUpper)
            assert isinstance(node.rig.model.lower, PlainCoulombViscous)
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()


def test_the_estimator_can_fit_the_test_laws_numeric_parameters(laws):
    assert LAW_NAMES["test_plain_cv"] == ("T_sl", "b_l")
    assert "test_plain_cv" in LAW_NAMES


def test_the_ros_descriptors_offer_and_validate_the_test_laws(params):
    pytest.importorskip("rcl_interfaces")
    from drill_rig.params import rig_changes, rig_descriptor

    lower, upper = rig_descriptor("friction_law"), rig_descriptor("upper_friction_law")
    assert "test_plain_cv" in lower.additional_constraints.split("one of ")[1].split("|")
    assert "test_plain_cv (test law)" in lower.description
    assert "test_symmetric" in upper.additional_constraints
    back = rig_changes(params, {"friction_law": "stribeck", "upper_friction_law": "asymmetric"})
    assert rig_changes(back, {"friction_law": "test_plain_cv",
                              "upper_friction_law": "test_symmetric"}) == params


def test_an_unregistered_law_is_rejected_naming_the_registered_ones():
    assert "test_plain_cv" not in law_names("lower")
    with pytest.raises(ParameterError) as err:
        load_parameters("torsional", {"friction_law": "test_plain_cv"})
    msg = str(err.value)
    assert "'friction_law' = 'test_plain_cv'" in msg
    assert "stribeck|coulomb|coulomb_viscous|neural" in msg
    with pytest.raises(ParameterError, match="'upper_friction_law' = 'x': expected one of "
                                             "asymmetric"):
        load_parameters("torsional", {"upper_friction_law": "x"})


def test_registration_refuses_a_taken_name_and_a_class_of_the_wrong_kind(laws):
    with pytest.raises(ValueError, match="'test_plain_cv'"):
        register_law(PlainCoulombViscous)

    class NotADataclass(LowerFriction):
        name = "test_bad"

    with pytest.raises(TypeError, match="dataclass"):
        register_law(NotADataclass)
    with pytest.raises(ValueError, match="'coulomb'"):
        register_law(CoulombFriction)
    assert "test_bad" not in law_names("lower")
