"""Every figure in docs/*.md comes from a file in reports/: fill the marked blocks, or check them.

A block names its file and holds its template in the opening comment; the lines up to the closing
marker are generated from it and never typed::

    <!-- figures reports/results.json
    | TD3–CPG | {{/target_seed0/TD3-CPG/success_rate:pct}} | {{/target_seed0/TD3-CPG/arrival_time_mean_s:.2f}} s |
    -->
    | TD3–CPG | 100 % | 14.55 s |
    <!-- /figures -->

A block may read more files, each under a name (``<!-- figures reports/results.json
bench=reports/bench_train.json``); a placeholder ``{{bench/ours/0/updates}}`` reads the named one.
A placeholder is ``{{[NAME]POINTER[:FORMAT][|JOIN][?NONE]}}``: POINTER is a JSON pointer (RFC 6901) into
the block's file (a ``*`` segment takes every entry of a list or object, in order, and JOIN, default
" / ", joins them); FORMAT is a Python format spec (``.2f``, ``,``, ``d``) or ``pct`` / ``pct1`` /
``pct2`` (a fraction as "99.9 %") or ``x`` / ``x2`` (a ratio as "4.25×"); NONE is the text for a
JSON null (without it a null is an error: a figure the file does not hold is never printed as
"None"); ``??NONE`` also stands for an object's last key that is absent (a row marked not applicable). A ``.jsonl`` file is read as a list of its lines' objects.

``python -m robofish_ros.apps.docs_figures`` re-renders docs/*.md in place after the reports
changed; ``--check`` only compares, lists every stale block (page, line, first differing line) and
exits 1. ``test/test_docs_figures.py`` runs the check in the default suite.
"""

from __future__ import annotations

import argparse
import difflib
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
OPEN = re.compile(r"^<!-- figures (?P<files>\S+(?:[ \t]+\S+=\S+)*)[ \t]*$")
TEMPLATE_END = "-->"
CLOSE = "<!-- /figures -->"
PLACEHOLDER = re.compile(r"\{\{(?P<body>.*?)\}\}")


class FiguresError(ValueError):
    """A block that cannot be rendered: the page, line, placeholder and what is wrong."""


@dataclass
class Block:
    files: dict  # name ("" for the first) -> path relative to the repository
    template: list[str]
    body: list[str]
    line: int  # 1-based line of the opening marker
    start: int  # index of the first generated line
    end: int  # index of the closing marker


def _load(path: Path):
    text = path.read_text()
    if path.suffix == ".jsonl":
        return [json.loads(line) for line in text.splitlines() if line.strip()]
    data = json.loads(text)
    if path.name == "results.json":  # the report's results file is typed: read it only in its declared shape
        from ..evaluation.results_schema import ResultsError, check

        try:
            check(data, str(path))
        except ResultsError as e:
            raise FiguresError(str(e)) from None
    return data


def _resolve(data, pointer: str, absent_ok: bool = False) -> list:
    """The values POINTER names (one, or several through ``*`` segments); with ``absent_ok`` a missing last
    key of an object reads as null."""
    if pointer and not pointer.startswith("/"):
        raise KeyError(f"a JSON pointer starts with '/', got {pointer!r}")
    values = [data]
    segments = pointer.split("/")[1:]
    for depth, raw in enumerate(segments):
        key = raw.replace("~1", "/").replace("~0", "~")
        nxt = []
        for v in values:
            if key == "*":
                nxt.extend(v.values() if isinstance(v, dict) else v)
            elif isinstance(v, dict):
                if key not in v and absent_ok and depth == len(segments) - 1:
                    nxt.append(None)
                elif key not in v:
                    near = difflib.get_close_matches(key, [str(k) for k in v], n=1)
                    raise KeyError(f"no key {key!r}" + (f" (nearest: {near[0]!r})" if near else ""))
                else:
                    nxt.append(v[key])
            elif isinstance(v, list):
                if not key.isdigit() or int(key) >= len(v):
                    raise KeyError(f"no index {key!r} in a list of {len(v)}")
                nxt.append(v[int(key)])
            else:
                raise KeyError(f"{key!r} below a {type(v).__name__}")
        values = nxt
    return values


def _format(value, spec: str) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        if spec:
            raise ValueError(f"format {spec!r} needs a number, got {value!r}")
        return str(value)
    if spec.startswith("pct"):
        digits = int(spec[3:] or 0)
        return f"{value * 100:.{digits}f} %"
    if spec.startswith("x"):
        digits = int(spec[1:] or 2)
        return f"{value:.{digits}f}×"
    return format(value, spec) if spec else str(value)


def _placeholder(data, body: str) -> str:
    none_text, absent_ok = None, False
    if "??" in body:
        body, none_text = body.split("??", 1)
        absent_ok = True
    elif "?" in body:
        body, none_text = body.split("?", 1)
    join = " / "
    if "|" in body:
        body, join = body.split("|", 1)
    pointer, _, spec = body.partition(":")
    values = _resolve(data, pointer.strip(), absent_ok)
    out = []
    for v in values:
        if v is None:
            if none_text is None:
                raise ValueError(f"{pointer} is null in the file (give the text for it: '?TEXT')")
            out.append(none_text)
        else:
            out.append(_format(v, spec))
    return join.join(out)


def parse(text: str, page: str = "<page>") -> list[Block]:
    lines = text.split("\n")
    blocks, i = [], 0
    while i < len(lines):
        m = OPEN.match(lines[i])
        if not m:
            if lines[i].startswith("<!-- figures"):
                raise FiguresError(f"{page}:{i + 1}: a figures marker is '<!-- figures reports/FILE.json', "
                                   f"the template on the lines below; got {lines[i]!r}")
            i += 1
            continue
        try:
            t_end = lines.index(TEMPLATE_END, i + 1)
            close = lines.index(CLOSE, t_end + 1)
        except ValueError:
            raise FiguresError(f"{page}:{i + 1}: the block opened here has no '{TEMPLATE_END}' line after its "
                               f"template or no '{CLOSE}' line after it") from None
        for j in range(t_end + 1, close):  # a close marker with text beside it, or a missing one, would
            # make this block swallow the page up to the next block's close when rendered
            if lines[j].startswith(("<!-- figures", "<!-- /figures")):
                raise FiguresError(f"{page}:{j + 1}: {lines[j]!r} inside the block opened at line {i + 1}: its "
                                   f"'{CLOSE}' line is missing or has text beside it")
        first, *named = m["files"].split()
        files = {"": first, **dict(n.split("=", 1) for n in named)}
        blocks.append(Block(files, lines[i + 1:t_end], lines[t_end + 1:close], i + 1, t_end + 1, close))
        i = close + 1
    return blocks


def render_block(block: Block, root: Path, page: str) -> list[str]:
    data = {}
    for name, file in block.files.items():
        if not (root / file).is_file():
            raise FiguresError(f"{page}:{block.line}: {file} does not exist")
        data[name] = _load(root / file)

    def fill(m):
        name = m["body"].split("/", 1)[0]
        file = block.files.get(name)
        try:
            if file is None:
                raise KeyError(f"no file named {name!r} in this block (named: {sorted(n for n in block.files if n)})")
            return _placeholder(data[name], m["body"][len(name):])
        except (KeyError, ValueError, TypeError) as e:
            msg = e.args[0] if e.args else e
            raise FiguresError(f"{page}:{block.line}: {{{{{m['body']}}}}} in {file}: {msg}") from None

    return [PLACEHOLDER.sub(fill, line) for line in block.template]


def render(text: str, root: Path = ROOT, page: str = "<page>") -> str:
    """The page with every block's generated lines replaced by its template filled from its file."""
    lines = text.split("\n")
    for block in reversed(parse(text, page)):
        lines[block.start:block.end] = render_block(block, root, page)
    return "\n".join(lines)


def stale(text: str, root: Path = ROOT, page: str = "<page>") -> list[str]:
    """One line per block whose generated text differs from what its file gives."""
    out = []
    for block in parse(text, page):
        want = render_block(block, root, page)
        if want != block.body:
            k = next((j for j, (a, b) in enumerate(zip(want, block.body)) if a != b), min(len(want), len(block.body)))
            have_line = block.body[k] if k < len(block.body) else "(missing)"
            want_line = want[k] if k < len(want) else "(none)"
            out.append(f"{page}:{block.start + k + 1}: from {', '.join(block.files.values())}: the page has {have_line!r}, "
                       f"the file gives {want_line!r}")
    return out


def pages(root: Path | None = None) -> list[Path]:
    return sorted(((root or ROOT) / "docs").glob("*.md"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m robofish_ros.apps.docs_figures",
                                     description="Fill the figures blocks of docs/*.md from reports/, or check them.")
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 if a page is out of date")
    parser.add_argument("pages", nargs="*", type=Path, help="pages (default: docs/*.md)")
    args = parser.parse_args(argv)
    problems, changed = [], []
    try:
        for path in args.pages or pages():
            page = str(path.resolve().relative_to(ROOT)) if path.resolve().is_relative_to(ROOT) else str(path)
            text = path.read_text()
            if args.check:
                problems += stale(text, ROOT, page)
            else:
                new = render(text, ROOT, page)
                if new != text:
                    path.write_text(new)
                    changed.append(page)
    except FiguresError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.check:
        for p in problems:
            print(p, file=sys.stderr)
        print(f"{len(problems)} stale figures block(s)" if problems else "every figures block matches its reports file")
        return 1 if problems else 0
    print("rendered " + (", ".join(changed) if changed else "nothing (every page up to date)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
