"""Every figure in docs/*.md comes from a file in reports/: each page's figures blocks equal
what their files give today, a number typed over a generated one is caught, and a placeholder the file
cannot fill is one clear error naming the page, the line and the key."""

import json
import re
from pathlib import Path

import pytest

from robofish_ros.apps import docs_figures
from robofish_ros.apps.docs_figures import FiguresError, render, stale

ROOT = Path(__file__).resolve().parents[1]
PAGES = docs_figures.pages(ROOT)


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_page_matches_its_reports_files(page):
    problems = stale(page.read_text(), ROOT, page.name)
    assert not problems, "\n".join(problems) + "\nre-render: python -m robofish_ros.apps.docs_figures"


def test_the_pages_hold_figures_blocks():
    blocks = {p.name: docs_figures.parse(p.read_text(), p.name) for p in PAGES}
    assert len(blocks["results.md"]) >= 5 and blocks["performance.md"]


def _generated_lines(text):
    out, inside = [], None
    for i, line in enumerate(text.split("\n")):
        if line.startswith("<!-- figures "):
            inside = "template"
        elif inside == "template" and line == "-->":
            inside = "body"
        elif line == "<!-- /figures -->":
            inside = None
        elif inside == "body":
            out.append(i)
    return out


def test_a_planted_wrong_number_is_caught():
    """Against the real results page: change one digit of a generated line; the check names that line."""
    text = (ROOT / "docs/results.md").read_text()
    lines = text.split("\n")
    arrival = json.loads((ROOT / "reports/results.json").read_text())["target_seed0"]["TD3-CPG"]["arrival_time_mean_s"]
    shown, planted = f"{arrival:.2f} s", f"{arrival + 0.01:.2f} s"
    target = next(i for i in _generated_lines(text) if shown in lines[i])
    lines[target] = lines[target].replace(shown, planted, 1)
    problems = stale("\n".join(lines), ROOT, "results.md")
    assert len(problems) == 1 and f"results.md:{target + 1}:" in problems[0] and planted[:-2] in problems[0], problems
    # and rendering puts the file's value back
    assert render("\n".join(lines), ROOT, "results.md") == text


def test_a_changed_reports_file_makes_the_page_stale(tmp_path):
    """The other way round: the page is unchanged, the file holds a new figure."""
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports/r.json").write_text(json.dumps({"a": {"rate": 0.5, "t": [1.234, 2.5, None]}}))
    page = ("intro\n<!-- figures reports/r.json\n| rate | {{/a/rate:pct1}} | {{/a/t/*:.1f?–}} s |\n-->\n"
            "| rate | 50.0 % | 1.2 / 2.5 / – s |\n<!-- /figures -->\nend")
    assert stale(page, tmp_path, "p.md") == []
    (tmp_path / "reports/r.json").write_text(json.dumps({"a": {"rate": 0.51, "t": [1.234, 2.5, None]}}))
    (problem,) = stale(page, tmp_path, "p.md")
    assert "p.md:5:" in problem and "51.0 %" in problem
    assert render(page, tmp_path, "p.md").split("\n")[4] == "| rate | 51.0 % | 1.2 / 2.5 / – s |"


def test_named_files_jsonl_and_pointer_escapes(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps({"x/y": 3, "m~n": 4.0}))
    (tmp_path / "b.jsonl").write_text('{"u": 1}\n\n{"u": 20000}\n')
    page = "<!-- figures a.json b=b.jsonl\n{{/x~1y:d}} {{/m~0n:x1}} {{b/1/u:,}} {{b/*/u|+}}\n-->\n<!-- /figures -->"
    assert render(page, tmp_path).split("\n")[3] == "3 4.0× 20,000 1+20000"


@pytest.mark.parametrize("placeholder, needle", [
    ("{{/a/rat}}", "no key 'rat' (nearest: 'rate')"),
    ("{{/a/t/2:.1f}}", "/a/t/2 is null"),
    ("{{/a/t/9}}", "no index '9' in a list of 3"),
    ("{{/a/name:.2f}}", "format '.2f' needs a number"),
    ("{{c/a}}", "no file named 'c'"),
    ("{{a/rate}}", "no file named 'a'"),
])
def test_a_placeholder_the_file_cannot_fill_names_page_line_and_key(tmp_path, placeholder, needle):
    (tmp_path / "r.json").write_text(json.dumps({"a": {"rate": 0.5, "t": [1, 2, None], "name": "x"}}))
    page = f"one\ntwo\n<!-- figures r.json\n{placeholder}\n-->\n<!-- /figures -->"
    with pytest.raises(FiguresError) as e:
        render(page, tmp_path, "p.md")
    assert str(e.value).startswith("p.md:3: ") and needle in str(e.value), str(e.value)


@pytest.mark.parametrize("page, needle", [
    ("<!-- figures r.json\nx\n", "has no '-->' line"),
    ("<!-- figures r.json\nx\n-->\nbody\n", "no '<!-- /figures -->' line"),
    ("<!-- figures\nx\n-->\n<!-- /figures -->", "a figures marker is"),
    ("<!-- figures missing.json\nx\n-->\n<!-- /figures -->", "missing.json does not exist"),
])
def test_a_broken_block_is_refused(tmp_path, page, needle):
    (tmp_path / "r.json").write_text("{}")
    with pytest.raises(FiguresError, match=re.escape(needle)):
        render(page, tmp_path, "p.md")


def test_the_command_checks_and_renders(tmp_path, capsys, monkeypatch):
    (tmp_path / "docs").mkdir()
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports/r.json").write_text('{"v": 2}')
    page = tmp_path / "docs/p.md"
    page.write_text("<!-- figures reports/r.json\nv = {{/v}}\n-->\nv = 1\n<!-- /figures -->\n")
    monkeypatch.setattr(docs_figures, "ROOT", tmp_path)
    assert docs_figures.main(["--check"]) == 1
    assert "docs/p.md:4:" in capsys.readouterr().err
    assert docs_figures.main([]) == 0 and "v = 2\n" in page.read_text()
    assert docs_figures.main(["--check"]) == 0
    page.write_text("<!-- figures reports/r.json\nv = {{/w}}\n-->\n<!-- /figures -->\n")
    assert docs_figures.main([]) == 2 and "no key 'w'" in capsys.readouterr().err


# a measured-looking figure: a number with a unit of time, a share, a ratio, a size, a torque, a rate
TYPED = re.compile(r"(?<![\w./-])\d[\d,]*(\.\d+)? ?(s|ms|µs|min|%|×|x|MB|m/s|k|M|N m|J/m|Hz)(?![\w/])")


def _prose(text):
    """The page without its figures blocks, code fences and code spans: what a person typed."""
    text = re.sub(r"<!-- figures .*?<!-- /figures -->", "", text, flags=re.S)
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    return re.sub(r"`[^`]*`", "", text)


#: what the pages may type outside a figures block: settings, bars, protocol parameters and datasheet
#: figures, never a measurement (those are rendered from reports/ in blocks). A page not listed may type none.
NOT_MEASURED = {
    "actuator.md": {"0.05 s", "0.01 s",  # the servo loop's time constants (config/fish.yaml)
                    "10 ms",  # the integration step; the rotor's assumed mechanical time constant
                    "100 Hz",  # the RK4 step's rate
                    "0 %",  # by construction (the limit), not a measurement: the measured figures are in a block
                    "2.94 N m", "6.9 N m", "1.27 N m"},  # servo figures as quoted by their makers (config/fish.yaml)
    "bags.md": {"0.5 s", "1 s", "2 s", "100 Hz"},  # flush / discovery intervals, a test's bound and rate
    "commands.md": {"0.2 m/s", "22 s", "30 s",  # protocol parameters (config/protocols.yaml)
                    "5 ×",  # five seeds times --num-fish
                    "90 %", "95 %"},  # the thresholds whose times are logged
    "currents.md": {"0.20 m/s", "0.25 m/s", "30 s"},  # protocol and training-water parameters
    "failures.md": {"0.5 s", "1 s", "2 s", "3 s", "5 s", "10 s", "30 s", "50 ms", "20 s"},  # timeouts and patience; Fast DDS's default lease
    "foxglove.md": {"0.1 s",  # the bridge's reaction to a subscription change (a bound it waits for)
                    "10 s",  # GOAL_HOLD_S, how long a client's goal waits for the graph's reader
                    "10 %"},  # the bridge's CPU aim
    "graph.md": {"180 s"},  # startup_timeout
    "hardware.md": {"50 Hz", "100 Hz",  # the command rate's default, a servo bus's range, the stand-in's rates
                    "0.15 s", "0.3 s",  # the estimator's window and the watchdog's timeout (defaults)
                    "5 m/s"},  # max_speed's default (config/graph.yaml)
    "model.md": {"0.1 s", "0.105 s", "0.2 s", "0.7 s", "0.75 s", "8 s", "18 s",  # model settings (config/)
                 "1.46 Hz",  # the paper's beat frequency (its Fig. 9), which tau is set to give
                 "65 %", "80 %", "95 %"},  # protocol geometry, station success share, interval level
    "performance.md": {"20×", "50×", "1 %", "20 MB", "100 µs", "1 M",  # SPEC's bars
                       "100 ms",  # the control period
                       "2 ms",  # the wall time a period may take at 50× (100 ms ÷ 50)
                       "0.9×", "1.0×",  # the simulator's goals against the commit before the actuator
                       "3 M"},  # the simulator's moonshot (fish-steps per second at N = 1024)
    "results.md": {"95 %"},  # the success a run must reach, and the confidence level of the intervals
    "training.md": {"95 %"},  # the confidence level of the bounds --stop-aims judges
    "robustness.md": {"0.1 s", "0.10 m/s",  # a perturbation's size: one control period, a current's speed
                      "30 %",  # the stall-torque-30 row's cut
                      "1.27 N m",  # the weak servo's stall torque as quoted by its maker
                      "95 %"},  # the interval level
    "ros2cli.md": {"0.5 s", "1 s", "5 s", "20 Hz"},  # spin times and patience (ros2cli's and ours), a test's rate
    "running.md": {"0.5 s", "3 s",  # flush interval, the wait before a node names its missing links
                   "0.1 s"},  # `ros2 topic pub`'s default keep-alive (a setting of ros2cli's)
    "seeds.md": {"95 %"},  # the interval level
}


def _pages():
    return sorted(p.name for p in (ROOT / "docs").glob("*.md"))


@pytest.mark.parametrize("name", _pages())
def test_no_page_types_a_measured_figure(name):
    """Every page holds its measured figures only in blocks, rendered from reports/ (settings and bars aside):
    a figure typed in prose goes stale silently when the reports change."""
    found = [m.group(0) for m in TYPED.finditer(_prose((ROOT / "docs" / name).read_text()))]
    typed = [f for f in found if f not in NOT_MEASURED.get(name, set())]
    assert not typed, (f"docs/{name}: {typed} typed outside a figures block: render it from its reports file, or, "
                       "if it is a setting or a bar, list it in NOT_MEASURED with why")


def test_the_allowed_figures_are_on_their_pages():
    """An allowance the page no longer needs is dropped, so the list stays a list of what is typed."""
    for name, allowed in NOT_MEASURED.items():
        found = {m.group(0) for m in TYPED.finditer(_prose((ROOT / "docs" / name).read_text()))}
        assert allowed <= found, f"docs/{name}: NOT_MEASURED lists {sorted(allowed - found)}, which it no longer types"


def test_a_typed_figure_in_prose_is_found():
    page = "a run took 14.55 s\n<!-- figures r.json\n{{/a}}\n-->\n3.5 ×\n<!-- /figures -->\n`9 ms` and 7× faster, 12 %"
    assert [m.group(0) for m in TYPED.finditer(_prose(page))] == ["14.55 s", "7×", "12 %"]
    assert [m.group(0) for m in TYPED.finditer("peaks at 4.1 N m, 0.73 M fish-steps/s, 1.46 Hz")] == \
        ["4.1 N m", "0.73 M", "1.46 Hz"]


def test_an_absent_key_reads_as_null_only_where_the_block_says_so(tmp_path):
    (tmp_path / "r.json").write_text(json.dumps({"rows": [{"rate": 0.5}, {"not_applicable": "why"}]}))
    page = "<!-- figures r.json\n{{/rows/*/rate:pct??n/a}}\n-->\n<!-- /figures -->"
    assert render(page, tmp_path).split("\n")[3] == "50 % / n/a"
    with pytest.raises(FiguresError, match="no key 'rate'"):
        render(page.replace("??", "?"), tmp_path)
    with pytest.raises(FiguresError, match="no key 'rows_'"):  # only the last key may be absent
        render(page.replace("/rows/", "/rows_/"), tmp_path)


def test_the_generated_reports_pages_are_their_json_rendered():
    """reports/REPORT.md and reports/joint-load.md are renderings of the JSON beside them, never edited by
    hand: a number that disagrees with its file fails here (the verdicts as reports/verdicts.json holds them;
    that they follow from the seeds studies: the slow test below)."""
    import importlib.util

    from robofish_ros.apps import report
    reports = ROOT / "reports"
    R = json.loads((reports / "results.json").read_text())
    R["robustness"] = report._robustness(reports)
    R["seeds"] = json.loads((reports / "seeds.json").read_text())
    R["verdicts"] = json.loads((reports / "verdicts.json").read_text())
    assert report.render(R) == (reports / "REPORT.md").read_text()
    spec = importlib.util.spec_from_file_location("joint_load_figures", ROOT / "scripts" / "joint_load_figures.py")
    jl = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(jl)
    both = json.loads((reports / "joint_load.json").read_text())
    assert jl.render(both["before"], both["after"]) == (reports / "joint-load.md").read_text()


@pytest.mark.slow
def test_the_verdicts_follow_from_the_seeds_studies(tmp_path):
    import shutil

    from robofish_ros.apps import report
    for name in report.SEED_STUDIES.values():
        shutil.copy(ROOT / "reports" / name, tmp_path / name)
    report._verdicts(tmp_path)
    assert json.loads((tmp_path / "verdicts.json").read_text()) == json.loads((ROOT / "reports" / "verdicts.json").read_text())


def test_a_close_marker_with_text_beside_it_is_refused_not_swallowed(tmp_path):
    """A close marker with text after it must not let the block run on to the next block's close (rendering
    would replace every line in between)."""
    (tmp_path / "r.json").write_text(json.dumps({"v": 1}))
    page = ("<!-- figures r.json\nv = {{/v}}\n-->\n<!-- /figures --> and then prose\n\nprose kept\n"
            "<!-- figures r.json\nw = {{/v}}\n-->\n<!-- /figures -->\n")
    with pytest.raises(FiguresError, match=r"<page>:4: '<!-- /figures --> and then prose' inside the block opened at line 1"):
        render(page, tmp_path)


def _declared(hint, segment: str):
    """The type the results schema declares one pointer segment down from ``hint`` (None: not declared;
    Any: an untyped part, whose insides the schema does not name)."""
    import typing

    for arg in typing.get_args(hint) if typing.get_origin(hint) is typing.Union else (hint,):
        if typing.is_typeddict(arg):
            return typing.get_type_hints(arg).get(segment)
        if typing.get_origin(arg) is dict and typing.get_args(arg):
            return typing.get_args(arg)[1]  # dict[str, Part]: any name, then a Part
    return typing.Any


def test_the_pages_read_results_json_by_keys_its_schema_declares():
    """Every placeholder into reports/results.json follows keys evaluation/results_schema declares, as far
    as the schema types the part (a misspelt key in a page fails here, not when a renderer runs)."""
    import typing

    from robofish_ros.evaluation.results_schema import Results

    checked, undeclared = 0, []
    for path in docs_figures.pages():
        for block in docs_figures.parse(path.read_text(), path.name):
            names = [n for n, f in block.files.items() if f == "reports/results.json"]
            for line in block.template:
                for m in docs_figures.PLACEHOLDER.finditer(line):
                    body = m["body"]
                    name = body.split("/", 1)[0]
                    if name not in names:
                        continue
                    pointer = re.split(r"[:|?]", body[len(name):], maxsplit=1)[0]
                    hint = Results
                    for seg in pointer.strip("/").split("/"):
                        if hint is typing.Any or seg == "*":
                            break
                        hint = _declared(hint, seg.replace("~1", "/").replace("~0", "~"))
                        if hint is None:
                            undeclared.append(f"{path.name}:{block.line}: {{{{{body}}}}}: {seg!r}")
                            break
                    checked += 1
    assert not undeclared, undeclared
    assert checked > 20


def test_a_results_file_of_another_shape_is_refused_by_the_pages(tmp_path):
    (tmp_path / "reports").mkdir()
    R = json.loads((docs_figures.ROOT / "reports" / "results.json").read_text())
    del R["model"]
    (tmp_path / "reports" / "results.json").write_text(json.dumps(R))
    page = "<!-- figures reports/results.json\n{{/meta/wall_s}}\n-->\nx\n<!-- /figures -->\n"
    with pytest.raises(FiguresError, match="results.json: /: no key 'model'"):
        render(page, tmp_path, "p.md")
