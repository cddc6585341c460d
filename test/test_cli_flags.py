"""The command line's own flag types and its parser (robofish_ros/cli.py): what each accepts, the
whole message of each refusal, the record of the flags a person gave (``--resume`` compares only
those), and errors as one JSON object under ``--json``. The ranges themselves are learning.config's
(test_flag_ranges.py)."""

import argparse
import json

import pytest

from robofish_ros import cli
from robofish_ros.learning.config import MAX_SEED


def _refusal(conv, text):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        conv(text)
    return str(e.value)


def test_seed_lists_take_commas_and_ranges():
    conv = cli._seed_list("--seeds")
    assert conv("0-4") == (0, 1, 2, 3, 4)
    assert conv("0,3,7") == (0, 3, 7)
    assert conv(" 2 , 5-6") == (2, 5, 6)
    assert conv(f"{MAX_SEED}") == (MAX_SEED,)
    assert conv("0") == (0,)
    assert conv("3-3") == (3,)


@pytest.mark.parametrize("text,message", [
    ("a", "--seeds 'a': write seeds as 0,1,2 or 0-4"),
    ("1-b", "--seeds '1-b': write seeds as 0,1,2 or 0-4"),
    ("1,1", "--seeds '1,1': distinct integers from 0 to 2147483647, e.g. 0-4"),
    ("4-2", "--seeds '4-2': distinct integers from 0 to 2147483647, e.g. 0-4"),
    (f"{MAX_SEED + 1}", f"--seeds '{MAX_SEED + 1}': distinct integers from 0 to 2147483647, e.g. 0-4"),
    ("0,-1", "--seeds '0,-1': write seeds as 0,1,2 or 0-4"),
])
def test_bad_seed_lists_are_refused_whole(text, message):
    assert _refusal(cli._seed_list("--seeds"), text) == message


def test_seeds_and_counts_are_ranges_of_their_own():
    seed, count = cli._seed("--seed"), cli._count("--episodes", 10)
    assert seed("0") == 0 and seed(str(MAX_SEED)) == MAX_SEED
    assert count("1") == 1 and count("10") == 10
    assert "--seed" in _refusal(seed, "-1") and str(MAX_SEED) in _refusal(seed, str(MAX_SEED + 1))
    assert "--episodes" in _refusal(count, "0") and "10" in _refusal(count, "11")
    assert cli._count("--jobs", 4, lo=0)("0") == 0


def test_float_lists():
    conv = cli._floats("--kp", hi=5.0, most=3)
    assert conv("0,2.5,5") == (0.0, 2.5, 5.0)
    assert _refusal(conv, "1,x") == "--kp must be comma-separated numbers, got '1,x'"
    assert _refusal(conv, "1,6") == "--kp values must be in [0, 5], got '1,6'"
    assert _refusal(conv, "-0.5") == "--kp values must be in [0, 5], got '-0.5'"
    assert _refusal(conv, "nan") == "--kp values must be in [0, 5], got 'nan'"
    assert _refusal(conv, "1,2,3,4") == "--kp takes at most 3 values, got 4"
    assert cli._floats("--kp")("100") == (100.0,)


def test_output_folders_and_files(tmp_path):
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    out_dir, out_png = cli._out_dir("--out"), cli._out_file("--plot", cli.FIGURE)
    assert out_dir(str(tmp_path / "new" / "deeper")) == str(tmp_path / "new" / "deeper")
    assert out_dir(str(tmp_path)) == str(tmp_path)
    assert _refusal(out_dir, str(a_file)) == f"--out {a_file}: is a file, not a folder"
    assert _refusal(out_dir, str(a_file / "sub")) == f"--out {a_file / 'sub'}: lies under {a_file}, which is a file, not a folder"
    assert out_png(str(tmp_path / "a.PNG")) == str(tmp_path / "a.PNG") and out_png(str(tmp_path / "n" / "b.svg"))
    assert _refusal(out_png, str(tmp_path)) == f"--plot {tmp_path} is a folder; give a file name such as {tmp_path / 'out.png'}"
    assert _refusal(out_png, str(tmp_path / "a.jpg")) == f"--plot {tmp_path / 'a.jpg'}: the file name must end in .png or .pdf or .svg"
    assert _refusal(out_png, str(a_file / "b.png")) == f"--plot {a_file / 'b.png'}: {a_file} is a file, not a folder"


def test_the_parser_records_exactly_the_flags_given():
    args = cli.build_parser().parse_args(["train", "--out", "x", "--utd", "0.5", "--no-confirm"])
    assert args._given == {"out", "utd", "no_confirm"}
    assert not hasattr(cli.build_parser().parse_args(["report"]), "_given")


def test_usage_errors_under_json_are_one_object(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["evaluate", "--episodes", "0", "--json"])
    assert e.value.code == 2
    out, err = capsys.readouterr()
    obj = json.loads(out.strip().splitlines()[-1])
    assert obj["exit_code"] == 2 and obj["error"].startswith("robofish evaluate: argument --episodes:")
    assert "argument --episodes" in err
    with pytest.raises(SystemExit):
        cli.main(["evaluate", "--episodes", "0"])
    assert capsys.readouterr().out == ""  # without --json, argparse's usage text alone (on stderr)


def test_a_command_error_names_the_command_once(capsys):
    assert cli.main(["evaluate", "--policy", "/no/such/file.safetensors", "--json"]) == 2
    out, err = capsys.readouterr()
    obj = json.loads(out.strip().splitlines()[-1])
    assert obj["command"] == "evaluate" and obj["exit_code"] == 2 and "file.safetensors" in obj["error"]
    assert err.startswith("robofish evaluate: error: ") and err.count("robofish evaluate: error:") == 1
    assert cli.main(["evaluate", "--policy", "/no/such/file.safetensors"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith("robofish evaluate: error: ")


def test_number_flags_state_their_range_and_unit():
    assert _refusal(cli._number("--x", int, 0, 5), "9") == "--x must be in [0, 5], got '9'"
    assert _refusal(cli._number("--x", int, 0, 5), "x") == "--x must be a whole number in [0, 5], got 'x'"
    assert _refusal(cli._number("--y", float, 0, 5, unit="s"), "9") == "--y must be in [0, 5] s, got '9'"


def test_float_lists_take_at_most_twenty_values_by_default():
    conv = cli._floats("--kp")
    assert len(conv(",".join(["1"] * 20))) == 20
    assert _refusal(conv, ",".join(["1"] * 21)) == "--kp takes at most 20 values, got 21"
