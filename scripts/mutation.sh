#!/usr/bin/env bash
# Mutation score per module: mutmut 2.x over the modules of setup.cfg [mutmut], each mutant tested
# by its module's fast test subset (mutmut_config.py), in a throw-away copy of the tree (mutmut
# edits the sources in place, so the working tree and anyone's tests in it stay untouched).
#
#   bash scripts/mutation.sh [--paths robofish_ros/evaluation/stats.py,...] [--rev HEAD] [--keep DIR]
#
# --rev measures a commit (git archive) instead of the working tree; --keep leaves the copy and its
# .mutmut-cache in DIR (then `cd DIR && mutmut show ID` shows a mutant).
#
# Prints one line per module: killed / total (survived, timeouts, suspicious). Several minutes per
# module on 2 cores; the whole set ~2 h.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="$ROOT/.venv/bin/python"
PATHS=""
WORK=""
REV=""
while [ $# -gt 0 ]; do
  case "$1" in
    --paths) PATHS="$2"; shift 2 ;;
    --keep) WORK="$2"; shift 2 ;;
    --rev) REV="$2"; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
if [ -z "$WORK" ]; then WORK="$(mktemp -d)"; trap 'rm -rf "$WORK"' EXIT; fi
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
"$ROOT/.venv/bin/mutmut" run "${ARGS[@]}" > mutmut.log 2>&1 || true
"$PY" - <<'EOF'
import sqlite3
from collections import Counter, defaultdict
db = sqlite3.connect(".mutmut-cache")
rows = db.execute("select f.filename, m.status from Mutant m join Line l on m.line = l.id "
                  "join SourceFile f on l.sourcefile = f.id")
by = defaultdict(Counter)
for f, s in rows:
    by[f][s] += 1
print(f"{'module':45s} {'killed/total':>14s}  survived timeout suspicious (skipped: out of scope)")
for f in sorted(by):
    c = by[f]
    total = sum(v for k, v in c.items() if k not in ("skipped", "untested"))
    killed = c["ok_killed"] + c["ok_suspicious"] + c["bad_timeout"]  # a mutant that hangs the tests is caught
    print(f"{f:45s} {killed:6d}/{total:<6d} {killed / max(total, 1):5.0%}  {c['bad_survived']:8d} {c['bad_timeout']:7d}"
          f" {c['ok_suspicious']:10d} ({c['skipped']})" + (f" untested {c['untested']}" if c["untested"] else ""))
EOF
