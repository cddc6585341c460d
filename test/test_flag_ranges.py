"""One range per training setting (learning.config.RANGES): the command line and TrainArgs' validate() refuse
the same values with the same message."""

import math

import pytest

from robofish_ros.cli import build_parser
from robofish_ros.learning.config import RANGES
from robofish_ros.learning.train import TrainArgs, validate


def _probes(allowed):
    """Values at, just inside and just outside both bounds, and some that are no numbers at all."""
    lo, hi = allowed.lo, allowed.hi
    if allowed.cast is int:
        return [lo - 1, lo, lo + 1, hi - 1, hi, hi + 1, 1.5, -(2**40), 2**40]
    return [lo, math.nextafter(lo, -math.inf), math.nextafter(lo, math.inf), (lo + hi) / 2, hi,
            math.nextafter(hi, math.inf), hi * 2 + 1, -1.0, math.nan, math.inf, -math.inf, 1]


def _cli_error(capsys, flag, text):
    """argparse's message for ``robofish train --flag text``, or None if it is accepted."""
    try:
        build_parser().parse_args(["train", "--out", "x", f"{flag}={text}"])  # "=": a text "-1" is no flag
    except SystemExit as e:
        assert e.code == 2
        line = capsys.readouterr().err.strip().splitlines()[-1]
        return line.split(f"argument {flag}: ", 1)[1]
    return None


def _validate_error(name, value):
    try:
        validate(TrainArgs(**{name: value}))
    except ValueError as e:
        return str(e)
    return None


def _without_value(message):  # "--utd must be in (0, 64], got '0'" -> "--utd must be in (0, 64]"
    return message.rsplit(", got ", 1)[0].rsplit("; got ", 1)[0]


@pytest.mark.parametrize("name", sorted(RANGES))
def test_each_range_is_refused_identically_by_argparse_and_validate(capsys, name):
    allowed = RANGES[name]
    refused = 0
    for value in _probes(allowed):
        text = repr(value) if isinstance(value, float) else str(value)
        cli, code = _cli_error(capsys, allowed.flag, text), _validate_error(name, value)
        assert (cli is None) == (code is None), (name, value, cli, code)
        if cli is not None:
            refused += 1
            assert _without_value(cli) == _without_value(code), (name, value)
            assert allowed.allowed() in cli and cli.startswith(allowed.flag + " must be"), cli
    assert refused >= 4  # both sides of both bounds at least


def test_validate_used_to_allow_what_the_command_line_refused():
    """--utd 100: refused by argparse ((0, 64]) and now by validate() too (it used to take any utd > 0)."""
    with pytest.raises(ValueError, match=r"^--utd must be in \(0, 64\], got 100\.0$"):
        validate(TrainArgs(utd=100.0))
    validate(TrainArgs(lr=None, minutes=None, n_step=None, stop_score=None))  # unset optional settings are fine
