#!/usr/bin/env bash
# Mutation score per module: mutmut 2.x over the modules of setup.cfg [mutmut], each mutant tested
# by its module's fast test subset (mutmut_config.py), in a throw-away copy of the tree (mutmut
# edits the sources in place, so the working tree and anyone's tests in it stay untouched).
#
#   bash scripts/mutation.sh [--paths robofish_ros/evaluation/stats.py,...] [--rev HEAD] [--keep DIR] [--save JSON]
#
# --rev measures a commit (git archive) instead of the working tree; --keep leaves the copy and its
# .mutmut-cache in DIR (then `cd DIR && mutmut show ID` shows a mutant). --save merges each module's
# counts and survivors into JSON (reports/mutation.json, which docs/testing.md's table is rendered from);
# a survivor mutmut_config.EQUIVALENT declares equivalent (with its reason) is counted apart.
# MUTMUT_SAMPLE=N tests about one mutant in N (mutmut_config.py). --report-only (with --keep DIR) runs
# nothing: it prints (and --save saves) the counts of the run kept in DIR.
#
# Prints one line per module: killed / total (survived, timeouts, suspicious). Several minutes per
# module on 2 cores; the whole set ~2 h.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="$ROOT/.venv/bin/python"
PATHS=""
WORK=""
REV=""
SAVE=""
REPORT_ONLY=""
while [ $# -gt 0 ]; do
  case "$1" in
    --paths) PATHS="$2"; shift 2 ;;
    --keep) WORK="$2"; shift 2 ;;
    --rev) REV="$2"; shift 2 ;;
    --save) SAVE="$(realpath -m "$2")"; shift 2 ;;
    --report-only) REPORT_ONLY=1; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
if [ -n "$REPORT_ONLY" ] && [ ! -f "$WORK/.mutmut-cache" ]; then
  echo "--report-only needs --keep DIR of an earlier run (no ${WORK:-DIR}/.mutmut-cache)" >&2; exit 2
fi
if [ -z "$WORK" ]; then WORK="$(mktemp -d)"; trap 'rm -rf "$WORK"' EXIT; fi
if [ -z "$REPORT_ONLY" ]; then
mkdir -p "$WORK"
cd "$ROOT"
if [ -n "$REV" ]; then
  git archive "$REV" | tar xf - -C "$WORK"
else
  git ls-files -co --exclude-standard | tar cf - -T - | tar xf - -C "$WORK"
fi
cd "$WORK"
# the copy's package first; a numba cache of its own (only numba-free modules are mutated); no
# pytest plugins (hypothesis and timeout are not used by these tests, and cost a second a run)
export PYTHONPATH="$WORK" NUMBA_CACHE_DIR="$WORK/.numba-cache" PYTEST_DISABLE_PLUGIN_AUTOLOAD=1
# the baseline run (and its time-out) uses the tests of every module mutated, with this venv's python
RUNNER="$("$PY" -c 'import sys, mutmut_config as m; print(m.baseline_runner(sys.argv[1]))' "$PATHS")"
ARGS=(--simple-output --no-progress --runner "$RUNNER")
[ -n "$PATHS" ] && ARGS+=(--paths-to-mutate "$PATHS")
REVISION="$(git -C "$ROOT" rev-parse --short HEAD)${REV:+ (--rev $REV)}"
[ -z "$REV" ] && [ -n "$(git -C "$ROOT" status --porcelain -- robofish_ros test mutmut_config.py)" ] && REVISION="$REVISION + working tree"
# what --report-only reports, and which modules this run mutated (a kept folder's cache may hold others, of
# an earlier run at another revision: they are not saved as this run's)
printf '%s\n%s\n%s\n' "$REVISION" "${MUTMUT_SAMPLE:-1}" "$PATHS" > .mutation-run
"$ROOT/.venv/bin/mutmut" run "${ARGS[@]}" > mutmut.log 2>&1 || true
else
  cd "$WORK"
fi
# the equivalent mutants as declared now (ROOT's mutmut_config.py), the revision and sample of the run
SAVE="$SAVE" ROOT="$ROOT" "$PY" - <<'EOF'
import datetime
import json
import os
import sqlite3
from collections import Counter, defaultdict

import sys

sys.path.insert(0, os.environ["ROOT"])
import mutmut_config  # noqa: E402

revision, sample, paths = ((open(".mutation-run").read().split("\n") + [""])[:3] if os.path.exists(".mutation-run")
                           else ("unknown", "1", ""))
run_paths = [p.strip() for p in paths.split(",") if p.strip()]
db = sqlite3.connect(".mutmut-cache")
rows = db.execute("select f.filename, m.status, l.line_number, l.line, m.\"index\" from Mutant m "
                  "join Line l on m.line = l.id join SourceFile f on l.sourcefile = f.id")
by = defaultdict(Counter)
survivors = defaultdict(list)
rows = list(rows)
if os.path.exists(mutmut_config.UNRECORDED):  # mutants mutmut tested but could not store (mutmut_config.py)
    for ln in open(mutmut_config.UNRECORDED):
        u = json.loads(ln)
        rows.append((u["file"], u["status"], u["line_number"], u["line"], u["index"]))
        print(f"recorded apart (mutmut could not store it): {u['file']}:{u['line_number'] + 1} #{u['index']} {u['status']}")
rows = [r for r in rows if not run_paths or any(r[0] == p or r[0].startswith(p.rstrip("/") + "/") for p in run_paths)]
for f, s, number, line, index in rows:
    reason = mutmut_config.EQUIVALENT.get(f, {}).get((line.strip(), index)) if s == "bad_survived" else None
    by[f]["equivalent" if reason else s] += 1
    if s == "bad_survived":
        survivors[f].append({"line": number + 1, "index": index, "code": line.strip(), "equivalent": reason})
surviving = {f: [x for x in v if not x["equivalent"]] for f, v in survivors.items()}
equivalents = {f: [x for x in v if x["equivalent"]] for f, v in survivors.items()}
print(f"{'module':45s} {'killed/total':>14s}  survived equivalent timeout suspicious (skipped: out of scope or sample)")
modules = {}
for f in sorted(by):
    c = by[f]
    total = sum(v for k, v in c.items() if k not in ("skipped", "untested"))
    killed = c["ok_killed"] + c["ok_suspicious"] + c["bad_timeout"]  # a mutant that hangs the tests is caught
    print(f"{f:45s} {killed:6d}/{total:<6d} {killed / max(total - c['equivalent'], 1):5.0%}  {c['bad_survived']:8d}"
          f" {c['equivalent']:10d} {c['bad_timeout']:7d} {c['ok_suspicious']:10d} ({c['skipped']})"
          + (f" untested {c['untested']}" if c["untested"] else ""))
    modules[f] = {"mutants": total, "killed": killed, "survived": c["bad_survived"], "equivalent": c["equivalent"],
                  "timeout": c["bad_timeout"], "suspicious": c["ok_suspicious"], "skipped": c["skipped"],
                  "untested": c["untested"], "score": killed / max(total - c["equivalent"], 1),
                  "sample": int(sample), "tests": (mutmut_config.runner_for(f) or "").split("--timeout=120 ")[-1],
                  "revision": revision, "date": datetime.date.today().isoformat(),
                  "survivors": sorted(surviving.get(f, []), key=lambda x: (x["line"], x["index"])),
                  "equivalents": sorted(equivalents.get(f, []), key=lambda x: (x["line"], x["index"]))}
if os.environ.get("SAVE"):
    path = os.environ["SAVE"]
    old = json.load(open(path)) if os.path.exists(path) else {}
    old.setdefault("modules", {}).update(modules)
    old["modules"] = dict(sorted(old["modules"].items()))
    with open(path + ".tmp", "w") as out:
        json.dump(old, out, indent=1, allow_nan=False)
        out.write("\n")
    os.replace(path + ".tmp", path)
    print(f"saved {path}")
EOF
