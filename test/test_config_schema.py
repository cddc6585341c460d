"""The config schema's rule kinds, its unknown-key check and its cross-checks, one behaviour at a time
(written from the mutation survivors of core/config_schema.py and core/config.py).

The rules are driven with values a config file can hold (what yaml.safe_load gives), and each expected
message is the one a user reads; the shipped values are the ones of config/*.yaml. Fast: no numba
kernel, no torch, no file but the shipped config (run with --noconftest in scripts/mutation.sh).
"""

import copy
import functools
import math
from pathlib import Path

import pytest

from robofish_ros.core import config
from robofish_ros.core.config_schema import Int, Num, Pair, Row, Rows, Vec, _Bad, leaves, problems, rule_for, unknown



@functools.cache
def shipped() -> config.Config:
    """The shipped config, loaded in the first test that needs it: a module-level load that fails is a
    collection error, exit status 2, which mutmut 2.x counts as a surviving mutant (it kills on 1 only)."""
    return config.load()


def refused(rule, value) -> str | None:
    """The rule's message for a value, or None if it accepts it."""
    try:
        rule.check(value)
    except _Bad as e:
        return str(e)
    return None


def values():
    return copy.deepcopy(shipped().values)


# ------------------------------------------------------------------------------------------ rule kinds
def test_num_bounds_closed_and_open():
    closed = Num(0.0, 2.0)
    assert refused(closed, 0.0) is None and refused(closed, 2.0) is None and refused(closed, 1) is None
    assert refused(closed, math.nextafter(0.0, -1)) == "must be in [0, 2]"
    assert refused(closed, math.nextafter(2.0, 3)) == "must be in [0, 2]"
    half_open = Num(0.0, 2.0, open_lo=True)
    assert refused(half_open, 0.0) == "must be in (0, 2]" and refused(half_open, 1e-300) is None
    assert refused(half_open, 2.0) is None
    upper_open = Num(-1.0, 0.5, open_hi=True)
    assert refused(upper_open, 0.5) == "must be in [-1, 0.5)" and refused(upper_open, -1.0) is None
    assert refused(upper_open, math.nextafter(0.5, 0)) is None


@pytest.mark.parametrize("value", [True, False, "1", None, [1.0], math.nan, math.inf, -math.inf])
def test_num_refuses_what_is_not_one_finite_number(value):
    assert refused(Num(-10.0, 10.0), value) == "must be a number in [-10, 10]"


def test_num_prints_bounds_as_written():
    assert Num(1e-6, 0.25).allowed() == "[1e-06, 0.25]"
    assert Num(0, 3, open_lo=True, open_hi=True).allowed() == "(0, 3)"


def test_int_whole_numbers_only_bounds_inclusive():
    rule = Int(2, 361)
    assert refused(rule, 2) is None and refused(rule, 361) is None
    for bad in (1, 362, 12.0, 12.5, True, "12", None):
        assert refused(rule, bad) == "must be a whole number in [2, 361]", bad


def test_pair_is_an_ordered_interval_inside_the_bounds():
    rule = Pair(-180.0, 180.0)
    assert refused(rule, [-180.0, 180.0]) is None and refused(rule, [5, 5]) is None
    allowed = "must be [low, high] with -180 <= low <= high <= 180"
    for bad in ([10.0, 5.0], [-181.0, 0.0], [0.0, 181.0], [0.0], [0.0, 1.0, 2.0], (0.0, 1.0), "0, 1", [0.0, "x"],
                ["x", 1.0], [0.0, math.nan], [True, 1.0]):
        assert refused(rule, bad) == allowed, bad


def test_vec_has_n_numbers_each_in_range():
    rule = Vec(2, -2.0, 2.0)
    assert refused(rule, [-2.0, 2.0]) is None
    allowed = "must be 2 numbers, each in [-2, 2]"
    for bad in ([0.0], [0.0, 0.0, 0.0], [0.0, 2.5], [-2.5, 0.0], [0.0, "a"], ["a", 0.0], (0.0, 0.0), 0.0,
                [0.0, math.inf], [0.0, True]):
        assert refused(rule, bad) == allowed, bad


SECTOR = Row((Num(-180.0, 180.0), Num(-180.0, 180.0), Int(0, 100)), ("low", "high", "count"))


def test_row_checks_each_column_and_names_it():
    assert refused(SECTOR, [-90.0, 90.0, 50]) is None
    assert refused(SECTOR, [-90.0, 90.0, 101]) == "its count 101 must be a whole number in [0, 100]"
    assert refused(SECTOR, [-90.0, 200.0, 5]) == "its high 200.0 must be in [-180, 180]"
    assert refused(SECTOR, [-200.0, 200.0, 5]).startswith("its low -200.0")  # the first bad column
    allowed = "must be [low: [-180, 180], high: [-180, 180], count: a whole number in [0, 100]]"
    for bad in ([-90.0, 90.0], [-90.0, 90.0, 5, 1], {"low": 1}, "x"):
        assert refused(SECTOR, bad) == allowed, bad


def test_rows_is_a_non_empty_list_of_rows_and_names_the_bad_one():
    rule = Rows(SECTOR)
    assert refused(rule, [[0.0, 1.0, 1], [2.0, 3.0, 4]]) is None
    assert refused(rule, [[0.0, 1.0, 1], [2.0, 3.0, -4]]) == "row 2: its count -4 must be a whole number in [0, 100]"
    assert refused(rule, [[0.0, 1.0, "1"]]).startswith("row 1: its count")
    assert refused(rule, []) == f"must be a non-empty list of rows {SECTOR.allowed()}"
    assert refused(rule, [0.0, 1.0, 1]).startswith("row 1: must be [low")
    assert refused(rule, {"a": [0.0, 1.0, 1]}).startswith("must be a non-empty list")


# ------------------------------------------------------------------------------------------ keys
def test_leaves_are_dotted_keys_of_every_level():
    assert list(leaves({"a": {"b": 1, "c": {"d": [2]}}, "e": 3})) == [("a.b", 1), ("a.c.d", [2]), ("e", 3)]


def test_rule_for_exact_wildcard_and_none():
    assert rule_for("sensor.range_sensor.beams") == Int(2, 361)
    assert rule_for("protocols.target.sectors.anything") is rule_for("protocols.target.sectors.*")
    assert rule_for("protocols.target.sectors.anything") is not None
    assert rule_for("sensor.range_sensor.beamz") is None and rule_for("nofile") is None


def test_the_shipped_values_have_no_problem():
    assert problems(values(), shipped().units) == []


def test_a_typo_is_named_with_the_nearest_key_under_its_group():
    v = values()
    v["sensor"]["range_sensor"]["beamz"] = 3
    assert problems(v) == [("sensor.range_sensor.beamz", None, "is not a known key (did you mean 'range_sensor.beams'?)")]


def test_a_typo_at_the_top_of_a_file_and_of_the_files():
    v = values()
    v["sensor"]["range_sensr"] = v["sensor"].pop("range_sensor")
    v["fishy"] = {"x": 1}
    bad = {key: why for key, _, why in problems(v)}
    # one message for the misspelt group, not one per key inside it; the group's keys are then missing
    assert bad["sensor.range_sensr"] == "is not a known key (did you mean 'range_sensor'?)"
    assert not any(k.startswith("sensor.range_sensr.") for k in bad)
    assert bad["fishy"] == "is not a known key (did you mean 'fish'?)"
    assert bad["sensor.range_sensor.beams"] == "is missing; it must be a whole number in [2, 361]"


def test_an_unknown_key_with_no_near_name_lists_the_known_ones():
    ((key, value, why),) = unknown({"sensor": {"range_sensor": {"qqqqqqqqq": 1}}})
    assert key == "sensor.range_sensor.qqqqqqqqq" and value is None
    assert why == "is not a known key (known here: beams, field_of_view, max_range, mount_forward, noise_std)"


def test_a_group_where_a_value_belongs_is_refused():
    assert unknown({"sensor": {"range_sensor": {"beams": {"value": 3}}}}) == [
        ("sensor.range_sensor.beams", None, "must be a whole number in [2, 361], not a group of keys")]


def test_free_named_sectors_are_the_rules_to_check():
    v = values()
    v["protocols"]["target"]["sectors"]["any_name"] = [0.0, 10.0, 0]
    assert problems(v) == []
    v["protocols"]["target"]["sectors"]["any_name"] = [0.0, 10.0, -1]
    ((key, value, why),) = problems(v)
    assert key == "protocols.target.sectors.any_name" and value == [0.0, 10.0, -1] and why.startswith("its count -1")


def test_a_bad_value_names_key_value_and_unit_where_the_unit_says_something():
    v = values()
    v["fish"]["geometry"]["body_length"] = 0.0
    v["sensor"]["range_sensor"]["beams"] = 1
    v["cpg"]["output"]["delta"] = [0.0, 9.0]
    bad = {key: (value, why) for key, value, why in problems(v, shipped().units)}
    assert bad["fish.geometry.body_length"] == (0.0, "must be in (0, 2] m")
    assert bad["sensor.range_sensor.beams"] == (1, "must be a whole number in [2, 361]")  # an Int has no unit
    assert bad["cpg.output.delta"] == ([0.0, 9.0], "must be 2 numbers, each in [-2, 2] rad per unit")
    assert len(bad) == 3
    # a dimensionless "1" is not printed, nor a unit without units given
    v = values()
    v["tasks"]["scenario_obstacle"]["path_fraction_range"] = [0.5, 2.0]
    assert problems(v, shipped().units)[0][2] == "must be [low, high] with 0 <= low <= high <= 1"
    v["fish"]["geometry"]["body_length"] = 0.0
    assert ("fish.geometry.body_length", 0.0, "must be in (0, 2]") in problems(v)


def test_a_missing_key_is_named_with_its_rule():
    v = values()
    del v["fish"]["geometry"]["body_length"]
    del v["protocols"]["target"]["sectors"]
    assert problems(v) == [("fish.geometry.body_length", None, "is missing; it must be (0, 2]"),
                           ("protocols.target.sectors", None, f"is missing; it must be {rule_for('protocols.target.sectors.x').allowed()}")]


# ------------------------------------------------------------------------------------------ cross-checks
def _only(v):
    (problem,) = problems(v)
    return problem


@pytest.mark.parametrize("proto", ["target", "target_hard"])
def test_sector_counts_add_up_and_bearings_are_ordered(proto):
    v = values()
    tgt = v["protocols"][proto]
    first = next(iter(tgt["sectors"]))
    tgt["sectors"][first][2] += 1
    total = tgt["episodes"] + 1
    assert _only(v) == (f"protocols.{proto}.episodes", tgt["episodes"],
                        f"must equal the sum of the {proto}.sectors counts ({total})")
    v = values()
    tgt = v["protocols"][proto]
    lo, hi, n = tgt["sectors"][first]
    tgt["sectors"][first] = [hi, lo, n]
    assert _only(v) == (f"protocols.{proto}.sectors.{first}", [hi, lo, n], "must have bearing low <= high")
    tgt["sectors"][first] = [lo, lo, n]  # a single bearing is a sector too
    assert problems(v) == []


def test_the_soft_knee_lies_below_the_joint_limit_and_the_servo_limit_within_it():
    v = values()
    limit = v["fish"]["joints"]["angle_limit"]
    v["fish"]["joints"]["soft_knee"] = limit
    assert _only(v) == ("fish.joints.soft_knee", limit, f"must be below fish.joints.angle_limit = {limit!r} deg")
    v["fish"]["joints"]["soft_knee"] = limit - 1e-6
    v["fish"]["joint_servo"]["angle_limit"] = limit  # equal to the mechanical limit: allowed
    assert problems(v) == []
    v["fish"]["joint_servo"]["angle_limit"] = limit + 1e-6
    assert _only(v) == ("fish.joint_servo.angle_limit", limit + 1e-6,
                        f"must not exceed the mechanical limit fish.joints.angle_limit = {limit!r} deg")


@pytest.mark.parametrize("period, ok", [(0.1, True), (0.01, True), (0.02, True), (0.005, False), (0.015, False),
                                        (0.1 + 1e-7, False), (0.1 + 1e-12, True)])
def test_the_control_period_is_a_whole_number_of_integration_steps(period, ok):
    v = values()
    assert v["fish"]["integration"]["dt"] == 0.01
    v["tasks"]["control"]["period"] = period
    want = [] if ok else [("tasks.control.period", period, "must be a whole number (>= 1) of fish.integration.dt = 0.01 s steps")]
    assert problems(v) == want


@pytest.mark.parametrize("key", ["tasks.control.episode_time", "protocols.target_hard.time_limit",
                                 "tasks.early_stop.window"])
def test_episode_and_window_times_are_at_least_one_period(key):
    v = values()
    period = v["tasks"]["control"]["period"]
    *path, name = key.split(".")
    node = v
    for p in path:
        node = node[p]
    node[name] = period  # exactly one period: allowed
    assert problems(v) == []
    node[name] = period - 0.01
    assert _only(v) == (key, period - 0.01, f"must be >= tasks.control.period = {period!r} s")


def test_only_the_first_time_problem_is_named():
    """The time checks are one chain: a bad period hides the times measured in periods."""
    v = values()
    v["tasks"]["control"]["period"] = 0.105
    v["tasks"]["control"]["episode_time"] = 0.01
    assert [k for k, _, _ in problems(v)] == ["tasks.control.period"]
    v["tasks"]["control"]["period"] = 0.1
    v["protocols"]["target_hard"]["time_limit"] = 0.01
    v["tasks"]["early_stop"]["window"] = 0.01
    assert [k for k, _, _ in problems(v)] == ["tasks.control.episode_time"]


def test_cross_checks_wait_until_every_key_is_in_range():
    v = values()
    v["fish"]["joints"]["soft_knee"] = v["fish"]["joints"]["angle_limit"]
    v["sensor"]["range_sensor"]["beams"] = 0
    assert [k for k, _, _ in problems(v)] == ["sensor.range_sensor.beams"]


# ------------------------------------------------------------------------------------------ core/config.py
def _refusal(tmp_path, edit) -> str:
    for name in config.CONFIG_FILES:
        (tmp_path / f"{name}.yaml").write_text((config.config_dir() / f"{name}.yaml").read_text())
    edit(tmp_path)
    with pytest.raises(config.ConfigError) as e:
        config.load(tmp_path)
    return str(e.value)


def test_one_bad_entry_is_one_line_naming_file_key_value_and_range(tmp_path):
    def edit(d):
        text = (d / "sensor.yaml").read_text()
        (d / "sensor.yaml").write_text(text.replace("beams:", "beamz:", 1))
    msg = _refusal(tmp_path, edit)
    assert msg.startswith(f"{tmp_path / 'sensor.yaml'}: range_sensor.beamz is not a known key") or \
        msg.startswith("2 config entries are refused:\n")  # the typo, and the key it hides as missing
    assert f"{tmp_path / 'sensor.yaml'}: range_sensor.beamz is not a known key (did you mean 'range_sensor.beams'?)" in msg
    assert f"{tmp_path / 'sensor.yaml'}: range_sensor.beams is missing" in msg


def test_several_bad_entries_are_counted_and_listed_one_a_line():
    msg_lines = None
    bad = {"sensor.range_sensor.beams": 1, "fish.geometry.body_length": -1.0}
    with pytest.raises(config.ConfigError) as e:
        shipped().override(bad)
    msg_lines = str(e.value).split("\n")
    assert msg_lines[0] == ("2 config entries are refused (after overriding sensor.range_sensor.beams, "
                            "fish.geometry.body_length):")
    where = shipped().directory
    assert sorted(msg_lines[1:]) == sorted([f"  {where / 'sensor.yaml'}: range_sensor.beams = 1: must be a whole number in [2, 361]",
                                            f"  {where / 'fish.yaml'}: geometry.body_length = -1.0: must be in (0, 2] m"])


def test_override_copies_checks_and_leaves_the_original():
    new = shipped().override("sensor.range_sensor.beams", 5)
    assert new["sensor.range_sensor.beams"] == 5 and shipped()["sensor.range_sensor.beams"] != 5
    assert new.units == shipped().units and new.units is not shipped().units and new.directory == shipped().directory
    with pytest.raises(config.ConfigError) as e:
        shipped().override("sensor.range_sensor.beams", 1)
    assert str(e.value) == (f"{shipped().directory / 'sensor.yaml'}: range_sensor.beams = 1: must be a whole number in "
                            "[2, 361] (after overriding sensor.range_sensor.beams)")
    with pytest.raises(config.ConfigError, match="missing config key 'sensor.range_sensor.beamz' \\(no 'beamz'\\)"):
        shipped().override("sensor.range_sensor.beamz", 5)
    # several values that are consistent only together
    limit = shipped()["fish.joints.angle_limit"]
    both = shipped().override({"fish.joints.angle_limit": limit + 5, "fish.joints.soft_knee": limit + 1})
    assert both["fish.joints.soft_knee"] == limit + 1 and both["fish.joints.angle_limit"] == limit + 5


def test_values_built_in_code_name_the_file_without_a_folder():
    loose = config.Config(values(), shipped().units, None)
    with pytest.raises(config.ConfigError) as e:
        loose.override("sensor.range_sensor.beams", 1)
    assert str(e.value).startswith("sensor.yaml: range_sensor.beams = 1: ")


def test_num_names_the_key():
    assert shipped().num("fish.integration.dt") == 0.01
    loose = config.Config({"a": {"s": "x", "n": math.nan, "i": -math.inf, "d": {"e": 1}}}, {})
    with pytest.raises(config.ConfigError, match="config key 'a.s' must be a number, got 'x'"):
        loose.num("a.s")
    with pytest.raises(config.ConfigError, match="config key 'a.d' must be a number"):
        loose.num("a.d")
    for key in ("a.n", "a.i"):
        with pytest.raises(config.ConfigError, match=f"config key '{key}' must be finite"):
            loose.num(key)
    with pytest.raises(config.ConfigError, match="missing config key 'a.s.t' \\(no 't'\\)"):
        loose["a.s.t"]


def test_a_leaf_needs_a_unit_and_a_group_must_be_a_mapping(tmp_path):
    def no_unit(d):
        (d / "cpg.yaml").write_text((d / "cpg.yaml").read_text() + "\nextra:\n  value: 1\n")
    assert _refusal(tmp_path, no_unit).endswith("cpg.extra: entry has a value but no 'unit'")

    def scalar(d):
        (d / "cpg.yaml").write_text((d / "cpg.yaml").read_text() + "\nextra: 3\n")
    assert _refusal(tmp_path, scalar).endswith("cpg.extra: expected a mapping or a {value, unit, why} entry, got 3")

    def top_list(d):
        (d / "currents.yaml").write_text("- 1\n")
    assert _refusal(tmp_path, top_list) == f"{tmp_path / 'currents.yaml'}: top level must be a mapping"


def test_config_dir_from_the_environment_is_used_or_refused(tmp_path, monkeypatch):
    files = ", ".join(f"{n}.yaml" for n in config.CONFIG_FILES)
    for name, what in (("nowhere", "no such folder"), ("file", "not a folder")):
        (tmp_path / "file").write_text("")
        monkeypatch.setenv("ROBOFISH_CONFIG", str(tmp_path / name))
        with pytest.raises(config.ConfigError) as e:
            config.config_dir()
        assert str(e.value) == (f"ROBOFISH_CONFIG={tmp_path / name}: {what} (it must hold {files}; unset it for the "
                                "defaults)")
    monkeypatch.setenv("ROBOFISH_CONFIG", str(tmp_path))
    (tmp_path / "fish.yaml").write_text("")
    with pytest.raises(config.ConfigError) as e:
        config.config_dir()
    assert str(e.value) == f"ROBOFISH_CONFIG={tmp_path}: the folder lacks " + ", ".join(
        f"{n}.yaml" for n in config.CONFIG_FILES if n != "fish")
    for name in config.CONFIG_FILES:
        (tmp_path / f"{name}.yaml").write_text("")
    assert config.config_dir() == tmp_path
    monkeypatch.delenv("ROBOFISH_CONFIG")
    assert (config.config_dir() / "fish.yaml").is_file()


def test_a_missing_file_or_bad_yaml_names_the_file(tmp_path):
    for name in config.CONFIG_FILES:
        (tmp_path / f"{name}.yaml").write_text((config.config_dir() / f"{name}.yaml").read_text())
    (tmp_path / "cpg.yaml").write_text("a: [1, 2\n")
    with pytest.raises(config.ConfigError) as e:
        config.load(tmp_path)
    assert str(e.value).startswith(f"{tmp_path / 'cpg.yaml'}: not valid YAML: ")
    (tmp_path / "cpg.yaml").unlink()
    with pytest.raises(config.ConfigError) as e:
        config.load(tmp_path)
    assert str(e.value) == f"missing config file {tmp_path / 'cpg.yaml'}"


def test_libyaml_reads_every_config_file_as_pyyaml_does():
    """config/*.yaml is read with libyaml's parser (0.4 s of every process's start otherwise): the same
    values, types and key order as PyYAML's own safe loader."""
    import yaml

    from robofish_ros.core import config as config_module

    if not getattr(yaml, "__with_libyaml__", False):
        pytest.skip("this PyYAML has no libyaml: the loader is PyYAML's own")
    assert config_module._LOADER is yaml.CSafeLoader
    for name in config_module.CONFIG_FILES:
        text = (Path(config_module.config_dir()) / f"{name}.yaml").read_text()
        fast, slow = yaml.load(text, Loader=config_module._LOADER), yaml.safe_load(text)
        assert fast == slow and repr(fast) == repr(slow), name
