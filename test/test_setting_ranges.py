"""learning.config.Range on its own: the
bounds, open or closed, the message for text and for values given in code. No torch, no command line
(test_flag_ranges.py checks that argparse and validate() agree on every RANGES entry)."""

import math


from robofish_ros.learning.config import RANGES, Range, TD3Config


def error(call, value) -> str | None:
    try:
        call(value)
    except ValueError as e:
        return str(e)
    return None


def test_a_closed_float_range():
    r = Range("--x", float, 0.0, 1.0)
    assert r.allowed() == "[0, 1]"
    assert r.parse("0") == 0.0 and r.parse("1") == 1.0 and r.check(0.5) == 0.5 and r.check(1) == 1
    assert error(r.parse, "1.0000001") == "--x must be in [0, 1], got '1.0000001'"
    assert error(r.parse, "-1e-9") == "--x must be in [0, 1], got '-1e-9'"
    assert error(r.check, math.nextafter(1.0, 2)) == f"--x must be in [0, 1], got {math.nextafter(1.0, 2)!r}"
    assert error(r.parse, "nan") == "--x must be finite, a number in [0, 1]; got 'nan'"
    assert error(r.check, -math.inf) == "--x must be finite, a number in [0, 1]; got -inf"
    assert error(r.parse, "half") == "--x must be a number in [0, 1], got 'half'"
    for bad in ("0.5", True, None, [0.5]):
        assert error(r.check, bad) == f"--x must be a number in [0, 1], got {bad!r}"


def test_an_open_lower_bound_and_a_unit():
    r = Range("--minutes", float, 0.0, 60.0, open_lo=True, unit="min")
    assert r.allowed() == "(0, 60] min"
    assert error(r.parse, "0") == "--minutes must be in (0, 60] min, got '0'"
    assert r.parse("1e-300") == 1e-300 and r.parse("60") == 60.0


def test_a_whole_number_range():
    r = Range("--n", int, 1, 64)
    assert r.allowed() == "[1, 64]"
    assert r.parse("1") == 1 and r.parse("64") == 64 and r.check(3) == 3
    assert error(r.parse, "0") == "--n must be in [1, 64], got '0'"
    assert error(r.parse, "65") == "--n must be in [1, 64], got '65'"
    assert error(r.parse, "1.5") == "--n must be a whole number in [1, 64], got '1.5'"
    for bad in (2.0, True, "3"):
        assert error(r.check, bad) == f"--n must be a whole number in [1, 64], got {bad!r}"


def test_an_unbounded_side_prints_as_infinity():
    assert Range("--a", float).allowed() == "[-inf, inf)"
    assert Range("--b", float, 0.5).allowed() == "[0.5, inf)"
    assert Range("--c", float, None, 2.0).allowed() == "[-inf, 2]"
    r = Range("--a", float)
    assert r.parse("-1e300") == -1e300 and r.check(1e300) == 1e300
    assert Range("--b", float, 0.5).check(1e300) == 1e300


def test_bounds_print_as_written():
    assert Range("--lr", float, 1e-6, 0.25).allowed() == "[1e-06, 0.25]"
    assert Range("--k", int, 0, 2**31 - 1).allowed() == "[0, 2147483647]"


def test_every_setting_names_its_own_flag():
    assert all(r.flag == "--" + name.replace("_", "-") for name, r in RANGES.items())


def test_ddpg_is_td3_without_its_three_changes():
    ddpg, td3 = TD3Config.ddpg(gamma=0.9), TD3Config(gamma=0.9)
    assert (ddpg.twin_critics, ddpg.policy_noise, ddpg.noise_clip, ddpg.policy_delay) == (False, 0.0, 0.0, 1)
    assert (td3.twin_critics, td3.policy_delay) == (True, 2) and td3.policy_noise > 0 and td3.noise_clip > 0
    assert ddpg.gamma == 0.9 and ddpg.batch_size == td3.batch_size and ddpg.tau == td3.tau
