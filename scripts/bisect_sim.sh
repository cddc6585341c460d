#!/usr/bin/env bash
# Where the simulator's time went: scripts/sim_speed.py on each COMMIT (a git worktree each, its own
# numba cache), ROUNDS rounds alternating the commits (the host's drift falls on all alike), kappa drawn
# and kappa 1; one numba thread, CPU time. Writes a JSON of every figure to OUT.
#   bash scripts/bisect_sim.sh OUT ROUNDS COMMIT [COMMIT ...]
set -euo pipefail
cd "$(dirname "$0")/.."
out=$1 rounds=$2
shift 2
probe=$PWD/scripts/sim_speed.py
source "$PWD/scripts/worktrees.sh"
worktrees robofish-bisect-sim "$@"
set -- "${commits[@]}"  # each commit by its hash from here on
for r in $(seq 1 "$rounds"); do
  for c in "$@"; do
    for k in drawn 1; do
      arg=(); [ "$k" = 1 ] && arg=(--kappa 1)
      v=$(cd "$work/$c" && NUMBA_NUM_THREADS=1 NUMBA_CACHE_DIR="$work/cache-$c" PYTHONPATH="$work/$c" "$py" "$probe" "${arg[@]}" | tail -1)
      echo "round $r  $c  kappa $k  $v fish-steps per CPU second" >&2
      echo "$c $k $v" >> "$rows"
    done
  done
done
"$py" - "$rows" "$out" "$rounds" "$@" <<'PY'
import json, subprocess, sys
rows, out, rounds, commits = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
got = {}
for line in open(rows):
    c, k, v = line.split()
    got.setdefault(c, {}).setdefault(k, []).append(float(v))
def subject(c):
    return subprocess.run(["git", "log", "-1", "--format=%s", c], capture_output=True, text=True).stdout.strip()[:100]
med = lambda v: sorted(v)[len(v) // 2]
base = commits[0]
res = {"rounds": rounds, "threads": 1, "envs": 1024, "baseline": base,
       "commits": [{"commit": c, "subject": subject(c),
                    **{f"kappa_{k}": {"fish_steps_per_cpu_s": v, "median": med(v),
                                      "ratio_to_baseline": med(v) / med(got[base][k])} for k, v in got[c].items()}}
                   for c in commits]}
json.dump(res, open(out, "w"), indent=1)
print(f"wrote {out}")
PY
