"""Claims about drill_sim.model.parameters: the shipped files are tables 4.1 and 5.1, and one
loader rejects every bad file or override with a one-line error naming key and value."""

import dataclasses
import math
import re

import pytest
from error_contract import one_line_error

from drill_sim.model.parameters import (
    PARAMETER_NAMES,
    ParameterError,
    RigParameters,
    config_dir,
    load_parameters,
    parameters_from_mapping,
    parse_override,
    resolve_config,
    to_yaml,
)

CONFIG = config_dir()

TABLE_4_1 = {
    "J_u": 0.4765, "k_m": 4.3228, "T_su": 0.37975, "dT_su": -0.00575, "b_u": 2.4245,
    "db_u": -0.0084, "k_theta": 0.0775, "J_A": 0.0414, "T_sl": 0.2781, "T_cl": 0.0473,
    "omega_sl": 1.4302, "delta_sl": 2.0575, "b_l": 0.0105,
}
TABLE_5_1_EXTRA = {
    "J_C": 0.0412, "e": 0.00489, "m_r": 9.9137, "m_t": 3.3202, "k_lat": 2974.25, "b_lat": 25.0,
}


def shipped_text(name="torsional"):
    return (CONFIG / f"{name}.yaml").read_text()


def write(tmp_path, text, name="rig.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def set_line(text, key, new_line):
    """Replace the line defining ``key`` (None removes it)."""
    pattern = re.compile(rf"^    {re.escape(key)}:.*\n", re.MULTILINE)
    assert pattern.search(text), key
    return pattern.sub("" if new_line is None else f"    {new_line}\n", text, count=1)


def line_of(text, start):
    """1-based number of the first line starting with ``start``."""
    return 1 + next(i for i, line in enumerate(text.splitlines()) if line.startswith(start))


def load_error(path) -> str:
    return one_line_error(ParameterError, load_parameters, path)


# ------------------------------------------------------------------ shipped files
def test_shipped_config_folder_holds_both_files():
    assert CONFIG is not None
    assert (CONFIG / "torsional.yaml").is_file() and (CONFIG / "full.yaml").is_file()


def test_torsional_config_equals_table_4_1():
    p = load_parameters(CONFIG / "torsional.yaml")
    assert p.model == "torsional" and p.friction_law == "stribeck"
    for key, value in TABLE_4_1.items():
        assert getattr(p, key) == value, key


def test_full_config_equals_table_5_1():
    p = load_parameters(CONFIG / "full.yaml")
    assert p.model == "full" and p.lateral_fixed is False
    for key, value in {**TABLE_4_1, **TABLE_5_1_EXTRA}.items():
        if key == "J_A":
            continue  # the full model uses J_C; J_A follows from (3.23), tested below
        assert getattr(p, key) == value, key


@pytest.mark.parametrize("name", ["torsional", "full"])
def test_bare_name_resolves_to_the_shipped_file(name):
    assert resolve_config(name) == CONFIG / f"{name}.yaml"
    assert load_parameters(name) == load_parameters(CONFIG / f"{name}.yaml")


def test_dataclass_defaults_equal_the_torsional_file():
    assert RigParameters() == load_parameters("torsional")


@pytest.mark.parametrize("name", ["torsional", "full"])
def test_u_Ep_is_0_1509_V_as_in_4_7(name):
    p = load_parameters(name)
    assert p.u_Ep == pytest.approx((0.37975 - 0.00575 + 0.2781) / 4.3228, rel=1e-12)
    assert round(p.u_Ep, 4) == 0.1509


def test_u_En_is_minus_upper_negative_static_plus_T_sl_over_k_m_as_in_4_11():
    p = load_parameters("torsional")
    assert p.u_En == pytest.approx(-(0.37975 + 0.00575 + 0.2781) / 4.3228, rel=1e-12)


def test_J_C_equals_J_A_minus_e2_m_r_within_1e_3_for_the_shipped_values():
    tors, full = load_parameters("torsional"), load_parameters("full")
    J_C = tors.J_A - full.e ** 2 * full.m_r                # (3.23)
    assert J_C == pytest.approx(full.J_C, rel=1e-3)
    assert full.J_A_eff == pytest.approx(tors.J_A, rel=1e-3)
    assert full.J_A_eff == pytest.approx(full.J_C + full.m_r * full.e ** 2, rel=1e-12)


def test_added_mass_5_kg_at_0_1_m_follows_5_15():
    p = load_parameters("full", {"added_mass": 5.0, "added_mass_radius": 0.1})
    m_r, e, J_C = 9.9137, 0.00489, 0.0412
    assert p.m_r_eff == pytest.approx(m_r + 5.0)
    assert p.e_eff == pytest.approx((m_r * e + 0.1 * 5.0) / (m_r + 5.0))
    assert p.J_C_eff == pytest.approx(J_C + 0.1 ** 2 * 5.0)
    assert p.J_A_eff == pytest.approx(p.J_C_eff + p.m_r_eff * p.e_eff ** 2)


def test_added_mass_on_the_torsional_model_adds_d2_dm_to_J_A():
    p = load_parameters("torsional", {"added_mass": 5.0, "added_mass_radius": 0.1})
    assert p.J_A_eff == pytest.approx(0.0414 + 0.05)


def test_no_added_mass_leaves_e_m_r_J_C_unchanged():
    p = load_parameters("full")
    assert (p.e_eff, p.m_r_eff, p.J_C_eff) == pytest.approx((p.e, p.m_r, p.J_C))


# ------------------------------------------------------------------ bad files
def test_unknown_key_is_rejected_naming_key_and_value(tmp_path):
    text = shipped_text().replace("    J_u: 0.4765", "    J_x: 1.25\n    J_u: 0.4765")
    msg = load_error(write(tmp_path, text))
    assert "'J_x'" in msg and "1.25" in msg and "unknown" in msg


def test_string_for_a_number_is_rejected_naming_key_and_value(tmp_path):
    msg = load_error(write(tmp_path, set_line(shipped_text(), "J_u", "J_u: heavy")))
    assert "'J_u'" in msg and "heavy" in msg and "number" in msg


# (config, the key's new line, what the one-line message must name)
BAD_VALUES = [
    pytest.param("torsional", "k_m: [4.3, 4.4]", ["'k_m'", "[4.3, 4.4]"],
                 id="list_for_a_number_naming_key_and_value"),
    pytest.param("torsional", "b_u: true", ["'b_u'", "True"], id="boolean_for_a_number"),
    pytest.param("torsional", "T_sl: .nan", ["'T_sl'", "nan", "finite"],
                 id="nan_as_not_finite"),
    pytest.param("torsional", "model: wobbly", ["'model'", "wobbly", "torsional|full"],
                 id="unknown_model_name_listing_the_choices"),
    pytest.param("torsional", "J_u: -0.4765", ["'J_u'", "-0.4765", "> 0"],
                 id="negative_inertia_naming_key_and_value"),
    pytest.param("full", "m_t: -1.0", ["'m_t'", "-1.0"],
                 id="negative_lateral_mass_of_the_full_model"),
    pytest.param("torsional", "T_cl: 0.3", ["'T_cl'", "0.3", "0.2781"],
                 id="coulomb_level_above_static_level"),
    pytest.param("torsional", "dT_su: -0.5", ["'dT_su'", "-0.5", "0.37975"],
                 id="dT_su_larger_than_T_su"),
]


@pytest.mark.parametrize("config, line, named", BAD_VALUES)
def test_a_bad_value_is_rejected_naming_it(tmp_path, config, line, named):
    key = line.split(":")[0]
    msg = load_error(write(tmp_path, set_line(shipped_text(config), key, line)))
    for part in named:
        assert part in msg, (part, msg)


@pytest.mark.parametrize("name, key", [("torsional", "J_A"), ("torsional", "T_sl"),
                                       ("full", "J_C"), ("full", "k_lat")])
def test_missing_required_key_is_rejected_naming_it(tmp_path, name, key):
    msg = load_error(write(tmp_path, set_line(shipped_text(name), key, None)))
    assert f"missing parameter {key!r}" in msg and name in msg


def test_missing_optional_key_falls_back_to_the_thesis_value(tmp_path):
    p = load_parameters(write(tmp_path, set_line(shipped_text(), "omega_sl", None)))
    assert p.omega_sl == 1.4302


def test_malformed_yaml_bad_indentation_names_the_line(tmp_path):
    text = shipped_text().replace("    k_m: 4.3228", "   k_m: 4.3228")
    line = line_of(text, "   k_m: 4.3228")
    msg = load_error(write(tmp_path, text))
    assert "malformed YAML" in msg and f"line {line}" in msg and "rig.yaml" in msg


def test_malformed_yaml_tab_names_the_line_and_the_tab(tmp_path):
    text = shipped_text().replace("    k_m: 4.3228", "\tk_m: 4.3228")
    line = line_of(text, "\tk_m: 4.3228")
    msg = load_error(write(tmp_path, text))
    assert "malformed YAML" in msg and f"line {line}" in msg and "\\t" in msg


def test_malformed_yaml_unclosed_bracket_is_one_line_error(tmp_path):
    text = shipped_text().replace("    J_u: 0.4765", "    J_u: [0.4765")
    msg = load_error(write(tmp_path, text))
    assert "malformed YAML" in msg and re.search(r"line \d+", msg)


def test_yaml_exponent_without_dot_is_a_number_as_the_ros2_parser_reads_it(tmp_path):
    text = set_line(shipped_text(), "lvdt_noise_std", "lvdt_noise_std: 3e-5")
    text = set_line(text, "J_u", "J_u: 4765E-4")
    p = load_parameters(write(tmp_path, text))
    assert p.lvdt_noise_std == 3e-5 and p.J_u == 0.4765


def test_file_without_ros_parameters_is_rejected(tmp_path):
    msg = load_error(write(tmp_path, "/**:\n  J_u: 0.4765\n"))
    assert "'/**'" in msg and "ros__parameters" in msg


def test_file_with_flat_keys_is_rejected(tmp_path):
    msg = load_error(write(tmp_path, "J_u: 0.4765\nk_m: 4.3228\n"))
    assert "one node section" in msg and "J_u" in msg


def test_file_with_two_node_sections_is_rejected(tmp_path):
    body = shipped_text().split("/**:\n", 1)[1]
    msg = load_error(write(tmp_path, f"plant:\n{body}controller:\n{body}"))
    assert "one node section" in msg and "plant" in msg and "controller" in msg


def test_key_beside_ros_parameters_is_rejected(tmp_path):
    text = shipped_text().replace("  ros__parameters:", "  extra: 1\n  ros__parameters:")
    msg = load_error(write(tmp_path, text))
    assert "'extra'" in msg


@pytest.mark.parametrize("text", ["", "# only a comment\n", "- 1\n- 2\n"])
def test_empty_or_non_mapping_file_is_rejected(tmp_path, text):
    msg = load_error(write(tmp_path, text))
    assert "ros__parameters" in msg


def test_empty_ros_parameters_is_rejected(tmp_path):
    msg = load_error(write(tmp_path, "/**:\n  ros__parameters:\n"))
    assert "ros__parameters must be a mapping" in msg


def test_a_named_node_section_is_accepted(tmp_path):
    text = shipped_text().replace("/**:", "plant:")
    assert load_parameters(write(tmp_path, text)) == load_parameters("torsional")


def test_nonexistent_config_is_a_parameter_error_naming_the_path(tmp_path):
    msg = load_error(tmp_path / "nope.yaml")
    assert "nope.yaml" in msg and "does not exist" in msg


def test_error_for_unknown_key_lists_the_known_names(tmp_path):
    text = shipped_text().replace("    J_u: 0.4765", "    Ju: 0.4765\n    J_u: 0.4765")
    msg = load_error(write(tmp_path, text))
    assert all(name in msg for name in PARAMETER_NAMES)


# ------------------------------------------------------------------ --set overrides
@pytest.mark.parametrize("text, expected", [
    ("T_sl=0.25", ("T_sl", 0.25)),
    (" T_sl = 0.25 ", ("T_sl", 0.25)),
    ("friction_law=coulomb", ("friction_law", "coulomb")),
    ("lateral_fixed=true", ("lateral_fixed", True)),
    ("nn_T=[0.1, 0.2]", ("nn_T", [0.1, 0.2])),
    ("sensor_seed=7", ("sensor_seed", 7)),
    ("lvdt_noise_std=1e-5", ("lvdt_noise_std", 1e-5)),
    ("J_u=", ("J_u", None)),
])
def test_override_is_parsed_as_NAME_equals_yaml_value(text, expected):
    assert parse_override(text) == expected


def test_override_with_unknown_name_is_rejected_naming_it():
    with pytest.raises(ParameterError, match="unknown parameter 'bogus'"):
        parse_override("bogus=1")


def test_override_without_equals_sign_is_rejected():
    with pytest.raises(ParameterError, match="expected NAME=VALUE"):
        parse_override("T_sl")


def test_override_with_malformed_yaml_value_is_rejected_in_one_line():
    with pytest.raises(ParameterError) as info:
        parse_override("nn_T=[1, 2")
    assert "\n" not in str(info.value) and "nn_T=[1, 2" in str(info.value)


def test_overrides_are_applied_and_validated():
    p = load_parameters("torsional", {"T_sl": 0.25, "friction_law": "coulomb"})
    assert p.T_sl == 0.25 and p.friction_law == "coulomb"
    with pytest.raises(ParameterError) as info:
        load_parameters("torsional", dict([parse_override("J_u=-1")]))
    msg = str(info.value)
    assert "--set" in msg and "'J_u'" in msg and "-1" in msg and "\n" not in msg
    with pytest.raises(ParameterError, match="'T_cl' = 0.5"):
        load_parameters("torsional", {"T_cl": 0.5})
    with pytest.raises(ParameterError, match="'J_u' = 'abc'"):
        load_parameters("torsional", {"J_u": "abc"})


def test_replace_validates_like_a_file():
    p = load_parameters("torsional")
    assert p.replace(T_sl=0.3).T_sl == 0.3
    with pytest.raises(ParameterError, match="'k_theta'"):
        p.replace(k_theta=0.0)
    with pytest.raises(ParameterError, match="unknown parameter 'k_thet'"):
        p.replace(k_thet=0.1)


def test_neural_law_needs_matching_nonempty_node_lists():
    base = RigParameters().as_dict()
    with pytest.raises(ParameterError, match="'nn_T'"):
        parameters_from_mapping({**base, "friction_law": "neural"})
    with pytest.raises(ParameterError, match="'nn_w'"):
        parameters_from_mapping({**base, "friction_law": "neural", "nn_T": [0.1, 0.2],
                                 "nn_w": [1.0]})


# ------------------------------------------------------------------ to_yaml
@pytest.mark.parametrize("name", ["torsional", "full"])
def test_to_yaml_round_trips_through_the_loader(tmp_path, name):
    p = load_parameters(name)
    path = write(tmp_path, to_yaml(p))
    assert load_parameters(path) == p


def test_to_yaml_round_trips_changed_values_and_a_named_node(tmp_path):
    p = load_parameters("full", {"added_mass": 0.6032, "added_mass_radius": 0.1085,
                                 "friction_law": "neural", "nn_T": [-0.1, 0.05],
                                 "nn_w": [2.0, 0.5], "lateral_fixed": True,
                                 "lvdt_noise_std": 1e-20, "sensor_seed": 3})
    text = to_yaml(p, node="plant")
    assert text.startswith("plant:\n  ros__parameters:\n")
    q = load_parameters(write(tmp_path, text))
    assert q == p
    assert isinstance(q.sensor_seed, int) and q.nn_T == (-0.1, 0.05)


def test_to_yaml_of_the_torsional_model_omits_the_lateral_keys():
    text = to_yaml(load_parameters("torsional"))
    for key in ("J_C", "m_r", "k_lat", "b_lat", "lateral_fixed", "nn_T"):
        assert f" {key}:" not in text
    assert " J_A:" in text


def test_every_numeric_default_is_finite():
    for key, value in RigParameters().as_dict().items():
        if isinstance(value, float):
            assert math.isfinite(value), key


def test_a_key_given_twice_is_an_error_naming_it_and_both_lines(tmp_path):
    path = tmp_path / "dup.yaml"
    path.write_text("/**:\n  ros__parameters:\n    model: torsional\n    J_u: 0.4\n"
                    "    J_u: 0.5\n")
    with pytest.raises(ParameterError, match=r"'J_u' appears twice \(lines 4 and 5\)"):
        load_parameters(path)


# ------------------------------------------------------------------ metadata
def test_every_field_carries_its_metadata_in_field_order():
    from drill_sim.model.parameters import PARAMETERS

    assert tuple(PARAMETERS) == tuple(f.name for f in dataclasses.fields(RigParameters))
    for name, info in PARAMETERS.items():
        assert info.name == name and info.doc and info.description, name
        assert info.default == getattr(RigParameters(), name), name
    kinds = {n: i.kind for n, i in PARAMETERS.items()}
    assert kinds["friction_law"] == kinds["upper_friction_law"] == kinds["model"] == "choice"
    assert (kinds["nn_T"], kinds["lateral_fixed"], kinds["sensor_seed"]) == ("list", "bool",
                                                                            "int")
    assert PARAMETERS["k_theta"].description == (
        "k_theta, torsional stiffness of the string, N m / rad (3.33); plausible "
        "[1e-09, 10000] N m / rad")
    assert PARAMETERS["dT_su"].bound is None and PARAMETERS["J_u"].bound == "> 0"


def test_every_number_has_a_plausible_range_holding_its_default_and_enforced():
    """Inertias, stiffnesses, friction levels ... within decades around the thesis values:
    the range is on the field, the default lies in it, a value outside is refused with
    the range and the reason."""
    from drill_sim.model.parameters import PARAMETERS, PLAUSIBLE_WHY

    for name, info in PARAMETERS.items():
        if info.kind not in ("float", "list"):
            continue
        lo, hi = info.plausible
        assert math.isfinite(lo) and math.isfinite(hi) and lo < hi, name
        for v in (info.default if info.kind == "list" else (info.default,)):
            assert lo <= v <= hi, name
    for name, value in (("J_u", 1e-300), ("k_theta", 1e12), ("T_sl", 1e300),
                        ("voltage_limit", 1e6)):
        with pytest.raises(ParameterError, match=re.escape(f"'{name}' = {value!r}: not in [")
                                                 + ".*" + re.escape(PLAUSIBLE_WHY)):
            RigParameters().replace(**{name: value})


def test_the_bounds_of_the_metadata_are_enforced_with_the_bound_in_the_message():
    from drill_sim.model.parameters import PARAMETERS

    base = RigParameters().as_dict()
    for name, info in PARAMETERS.items():
        if info.bound is None:
            continue
        bad = 0.0 if info.bound == "> 0" else -1.0
        with pytest.raises(ParameterError) as err:
            parameters_from_mapping({**base, name: bad}, source="x")
        assert str(err.value) == f"x: parameter {name!r} = {bad!r}: must be {info.bound}"


def test_required_keys_follow_the_models_each_parameter_enters():
    from drill_sim.model.parameters import REQUIRED

    assert REQUIRED["torsional"] == ("J_u", "k_m", "T_su", "dT_su", "b_u", "db_u", "k_theta",
                                     "J_A", "T_sl")
    assert REQUIRED["full"] == ("J_u", "k_m", "T_su", "dT_su", "b_u", "db_u", "k_theta",
                                "J_C", "e", "m_r", "m_t", "k_lat", "b_lat", "T_sl")


def test_the_upper_friction_law_is_a_parameter_of_the_shipped_files():
    for name in ("torsional", "full"):
        assert load_parameters(name).upper_friction_law == "asymmetric"
        assert "    upper_friction_law: asymmetric" in shipped_text(name)
    assert " upper_friction_law: asymmetric" in to_yaml(load_parameters("torsional"))
