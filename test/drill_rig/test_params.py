"""ROS parameters of the plant from RigParameters (drill_rig.params): descriptors, the
configs read by ROS's own parameter-file parser, validation by drill_sim, CLI errors."""

from __future__ import annotations

import math

import pytest

from drill_rig.params import (
    NodeParam,
    check_node_value,
    rig_changes,
    rig_descriptor,
    split_ros_args,
)
from drill_sim.model.parameters import (
    PARAMETER_NAMES,
    PARAMETERS,
    ParameterError,
    RigParameters,
    load_parameters,
    parameters_from_mapping,
)


def test_every_rig_parameter_has_a_typed_descriptor_with_its_unit():
    from rcl_interfaces.msg import ParameterType

    units = ("kg", "N", "m", "V", "rad", "s", "count", "seed", "-", "model", "law",
             "constraints")
    for name in PARAMETER_NAMES:
        d = rig_descriptor(name)
        assert d.name == name and any(u in d.description for u in units), name
    assert rig_descriptor("model").type == ParameterType.PARAMETER_STRING
    assert rig_descriptor("lateral_fixed").type == ParameterType.PARAMETER_BOOL
    assert rig_descriptor("sensor_seed").type == ParameterType.PARAMETER_INTEGER
    k_theta = rig_descriptor("k_theta")
    assert k_theta.type == ParameterType.PARAMETER_DOUBLE
    rng = k_theta.floating_point_range[0]     # the plausible range of the metadata
    assert (rng.from_value, rng.to_value) == PARAMETERS["k_theta"].plausible == (1e-9, 1e4)
    assert "N m / rad" in k_theta.description
    assert rig_descriptor("nn_T").type == ParameterType.PARAMETER_DOUBLE_ARRAY


def test_descriptors_are_read_from_the_parameter_metadata():
    from rcl_interfaces.msg import ParameterType

    from drill_sim.model.parameters import PARAMETERS

    for name, info in PARAMETERS.items():
        d = rig_descriptor(name)
        assert d.description == info.description, name
        if info.kind == "float":
            assert d.additional_constraints == (info.bound or ""), name
            assert [(r.from_value, r.to_value) for r in d.floating_point_range] == [
                info.plausible], name
    for name in ("friction_law", "upper_friction_law"):
        d = rig_descriptor(name)
        assert d.type == ParameterType.PARAMETER_STRING
        assert d.additional_constraints == "one of " + "|".join(PARAMETERS[name].options())
    assert rig_descriptor("friction_law").additional_constraints == (
        "one of stribeck|coulomb|coulomb_viscous|neural")
    assert rig_descriptor("upper_friction_law").additional_constraints == "one of asymmetric"
    assert "stribeck (4.2)" in rig_descriptor("friction_law").description


def test_a_run_time_change_is_validated_by_drill_sim_with_the_same_message():
    current = load_parameters("torsional")
    with pytest.raises(ParameterError) as ros:
        rig_changes(current, {"T_cl": 0.5})
    with pytest.raises(ParameterError) as core:
        parameters_from_mapping({**current.as_dict(), "T_cl": 0.5}, source="set_parameters")
    assert str(ros.value) == str(core.value)
    assert "'T_cl' = 0.5" in str(ros.value) and "T_sl" in str(ros.value)
    changed = rig_changes(current, {"T_sl": 0.35, "nn_T": []})
    assert changed.T_sl == 0.35 and changed.J_A == current.J_A


def test_node_parameters_name_the_bad_value():
    rate = NodeParam("rate", 1000.0, "Hz", minimum=0.0, exclusive_minimum=True)
    assert check_node_value(rate, 250.0, "x") == 250.0
    for bad, why in ((-3.0, "must be > 0"), (0.0, "must be > 0"), (math.nan, "finite"),
                     ("fast", "expected a number"), (True, "expected a number")):
        with pytest.raises(ParameterError, match=why) as err:
            check_node_value(rate, bad, "set_parameters")
        assert f"'rate' = {bad!r}" in str(err.value)


def test_ros_args_are_split_off_the_node_options():
    assert split_ros_args(["--config", "full", "--ros-args", "-p", "a:=1"]) == (
        ["--config", "full"], ["--ros-args", "-p", "a:=1"])
    assert split_ros_args(["--sim-time"]) == (["--sim-time"], [])


@pytest.fixture
def ros_args():
    """rclpy initialised with the given command line, shut down afterwards."""
    import rclpy

    contexts = []

    def init(*args):
        rclpy.init(args=["test", "--ros-args", *args])
        contexts.append(True)

    yield init
    if contexts and rclpy.ok():
        rclpy.shutdown()


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_rosidl_reads_the_shipped_configs_as_drill_sim_does(ros_args, config):
    """`--ros-args --params-file config/<x>.yaml`: ROS's own parser gives the plant the
    same RigParameters as drill_sim.load_parameters (the /** layout of config/)."""
    from drill_rig.nodes.plant import PlantNode
    from drill_sim.model.parameters import resolve_config

    ros_args("--params-file", str(resolve_config(config)))
    plant = PlantNode(RigParameters())
    try:
        assert plant.rig.params == load_parameters(config)
        assert plant.rig.model.name == config
    finally:
        plant.destroy_node()


def test_an_unknown_or_bad_parameter_at_start_up_is_an_error(ros_args):
    from drill_rig.nodes.plant import PlantNode

    ros_args("-p", "T_sll:=0.3")
    with pytest.raises(ParameterError, match="unknown parameter 'T_sll'"):
        PlantNode(RigParameters())


def test_inconsistent_parameters_at_start_up_are_an_error(ros_args):
    from drill_rig.nodes.plant import PlantNode

    ros_args("-p", "T_cl:=0.4")
    with pytest.raises(ParameterError, match="'T_cl' = 0.4"):
        PlantNode(RigParameters())


def test_plant_command_line_errors_are_one_line_and_exit_2(capsys):
    from drill_rig.nodes import plant

    assert plant.main(["--config", "no_such_config"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "drill-rig: error: config file 'no_such_config' does not exist"
    assert plant.main(["--rate", "-1"]) == 2
    assert "'rate' = -1.0: must be > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        plant.main(["--no-such-option"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.startswith("drill-rig: error: plant: unrecognized")


def test_setting_config_at_run_time_swaps_in_every_parameter_of_that_file(ros_args):
    """Torsional -> full while turning: the full model takes over the angles and speeds
    (lateral state 0), and the ROS parameters now read as config/full.yaml."""
    from rclpy.parameter import Parameter

    from drill_rig.nodes.plant import PlantNode
    from drill_rig.params import read_rig_parameters

    ros_args()
    plant = PlantNode(load_parameters("torsional"), {"sim_time": True})
    try:
        plant.rig.command(plant.rig.t, 4.0)
        plant.rig.advance(2000)
        before = plant.rig.sim.y.copy()
        bad = plant.set_parameters([Parameter("config", value="nope")])[0]
        assert not bad.successful and "'nope' does not exist" in bad.reason
        ok = plant.set_parameters([Parameter("config", value="full")])[0]
        assert ok.successful, ok.reason
        plant._apply_config(plant._pending_config)       # what the next timer tick does
        assert plant.rig.params == load_parameters("full")
        assert read_rig_parameters(plant) == plant.rig.params
        y = plant.rig.sim.y
        assert plant.rig.model.name == "full" and y.shape == (8,)
        assert list(y[[0, 1, 4, 5]]) == list(before) and not y[[2, 3, 6, 7]].any()
        plant.rig.advance(100)
        assert plant.rig.sim.t == pytest.approx(2.1)
    finally:
        plant.destroy_node()


def ros2_param_dump(node) -> str:
    """What ``ros2 param dump /plant`` prints for ``node`` (ros2param 0.36's dump verb:
    every listed parameter, sorted, values as parameter_value_to_python gives them,
    dotted names nested, ``yaml.dump(default_flow_style=False)``)."""
    import yaml
    from rclpy.parameter import parameter_value_to_python

    names = sorted(node.list_parameters([], 0).names)
    section: dict = {}
    for name in names:
        value = parameter_value_to_python(node.get_parameter(name).get_parameter_value())
        *parents, leaf = name.split(".")
        box = section
        for part in parents:
            box = box.setdefault(part, {})
        box[leaf] = value
    return yaml.dump({node.get_fully_qualified_name(): {"ros__parameters": section}},
                     default_flow_style=False)


def _values(node) -> dict:
    from rclpy.parameter import parameter_value_to_python

    return {name: parameter_value_to_python(node.get_parameter(name).get_parameter_value())
            for name in node.list_parameters([], 0).names}


def test_a_parameter_dump_loads_back_with_params_file(ros_args, tmp_path):
    """`ros2 param dump` of a tuned plant (empty nn_T/nn_w included: `nn_T: []`) given
    back with --params-file gives a plant with the same value of every parameter."""
    from rclpy.parameter import Parameter

    from drill_rig.nodes.plant import PlantNode

    ros_args("-p", "config:=torsional")
    plant = PlantNode(RigParameters())
    try:
        ok = plant.set_parameters([Parameter("T_sl", value=0.31), Parameter("rate", value=500.0),
                                   Parameter("command_timeout", value=2.5)])
        assert all(r.successful for r in ok), ok
        dump = ros2_param_dump(plant)
        before = _values(plant)
        params = plant.rig.params
    finally:
        plant.destroy_node()
        import rclpy
        rclpy.shutdown()
    assert "    nn_T: []\n" in dump and "    nn_w: []\n" in dump
    # what an rclcpp node's dump adds: the QoS overrides of its publishers
    dump += ("    qos_overrides:\n      /parameter_events:\n        publisher:\n"
             "          depth: 1000\n")
    path = tmp_path / "plant.yaml"
    path.write_text(dump)
    ros_args("--params-file", str(path))
    again = PlantNode(RigParameters())
    try:
        assert _values(again) == before
        assert again.rig.params == params and again.rig.params.T_sl == 0.31
        assert again.rig.rate == 500.0 and again.rig.command_timeout == 2.5
    finally:
        again.destroy_node()
    # the same file as the plant's --config (its own and ROS's keys are skipped)
    from drill_rig.nodes import plant as plant_module
    assert load_parameters(path, ignore=plant_module._NODE_ROWS) == params


def test_the_list_parameters_are_double_arrays_also_when_empty(ros_args):
    from rclpy.parameter import Parameter

    from drill_rig.nodes.plant import PlantNode

    ros_args("-p", "nn_T:=[1, 2]")
    plant = PlantNode(load_parameters("torsional"))
    try:
        for name in ("nn_T", "nn_w"):
            assert plant.get_parameter(name).type_ == Parameter.Type.DOUBLE_ARRAY
            assert plant.describe_parameter(name).type == Parameter.Type.DOUBLE_ARRAY.value
        assert list(plant.get_parameter("nn_T").value) == [1.0, 2.0]
        assert list(plant.get_parameter("nn_w").value) == []
        # what `ros2 param set /plant nn_T "[]"` sends: an empty bool array
        result = plant.set_parameters([Parameter("nn_T", Parameter.Type.BOOL_ARRAY, [])])[0]
        assert result.successful, result.reason
        assert plant.get_parameter("nn_T").type_ == Parameter.Type.DOUBLE_ARRAY
        assert plant.rig.params.nn_T == ()
        bad = plant.set_parameters([Parameter("nn_T", value="abc")])[0]
        assert not bad.successful and "Wrong parameter type" in bad.reason
    finally:
        plant.destroy_node()


def test_an_integer_is_accepted_for_a_double_parameter(ros_args):
    """`-p J_u:=1` at start-up and `ros2 param set /plant J_u 2` (an INTEGER parameter
    value) set the double parameters; a non-number is still refused by type."""
    from rclpy.parameter import Parameter

    from drill_rig.nodes.plant import PlantNode

    ros_args("-p", "J_u:=1", "-p", "rate:=500")
    plant = PlantNode(load_parameters("torsional"))
    try:
        assert plant.rig.params.J_u == 1.0 and plant.rig.rate == 500.0
        assert plant.get_parameter("J_u").type_ == Parameter.Type.DOUBLE
        result = plant.set_parameters([Parameter("J_u", Parameter.Type.INTEGER, 2)])[0]
        assert result.successful, result.reason
        assert plant.rig.params.J_u == 2.0
        assert plant.get_parameter("J_u").value == 2.0
        assert isinstance(plant.get_parameter("J_u").value, float)
        bad = plant.set_parameters([Parameter("J_u", value="heavy")])[0]
        assert not bad.successful and "Wrong parameter type" in bad.reason
    finally:
        plant.destroy_node()


def test_the_clock_rate_is_a_plant_parameter(ros_args):
    """clock_hz (the most /clock messages per plant and per wall second) from the
    command line (an integer literal) and at run time; 0 is refused."""
    from rclpy.parameter import Parameter

    from drill_rig.nodes.plant import PlantNode

    ros_args("-p", "clock_hz:=20")
    plant = PlantNode(load_parameters("torsional"), {"sim_time": True})
    try:
        assert plant.streams.clock_hz == 20.0
        assert plant.set_parameters([Parameter("clock_hz", value=50.0)])[0].successful
        assert plant.streams.clock_hz == 50.0
        bad = plant.set_parameters([Parameter("clock_hz", value=0.0)])[0]
        assert not bad.successful and plant.streams.clock_hz == 50.0
    finally:
        plant.destroy_node()
