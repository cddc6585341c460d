#!/usr/bin/env bash
# Where the graph's time went: scripts/graph_speed.py on each COMMIT (a git worktree each), ROUNDS rounds
# alternating the commits (the host's drift falls on all alike), every node in one process and a
# process each, the rclpy ring probe before each round. Writes a JSON of every figure to OUT.
#   bash scripts/bisect_graph.sh OUT ROUNDS EPISODES COMMIT [COMMIT ...]
set -euo pipefail
cd "$(dirname "$0")/.."
out=$1 rounds=$2 episodes=$3
shift 3
probe=$PWD/scripts/graph_speed.py
source "$PWD/scripts/worktrees.sh"
worktrees robofish-bisect-graph "$@"
set -- "${commits[@]}"  # each commit by its hash from here on
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
for r in $(seq 1 "$rounds"); do
  ring=$("$py" -c "from robofish_ros.apps.ring_probe import ring_ms_per_lap; print(f'{ring_ms_per_lap():.3f}')")
  echo "round $r  ring probe $ring ms per lap of 4 hops" >&2
  echo "ring - $ring" >> "$rows"
  for c in "$@"; do
    for mode in composed separate; do
      arg=(); [ "$mode" = composed ] && arg=(--composed)
      v=$(cd "$work/$c" && PYTHONPATH="$work/$c" "$py" "$probe" --episodes "$episodes" "${arg[@]}" 2>/dev/null | tail -1)
      echo "round $r  $c  $mode  ${v}x real time" >&2
      echo "$c $mode $v" >> "$rows"
    done
  done
done
"$py" - "$rows" "$out" "$rounds" "$episodes" "$@" <<'PY'
import json, subprocess, sys
rows, out, rounds, episodes, commits = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5:]
got, ring = {}, []
for line in open(rows):
    c, mode, v = line.split()
    if c == "ring":
        ring.append(float(v))
    else:
        got.setdefault(c, {}).setdefault(mode, []).append(float(v))
def subject(c):
    return subprocess.run(["git", "log", "-1", "--format=%s", c], capture_output=True, text=True).stdout.strip()[:100]
mean = lambda v: sum(v) / len(v)
base = commits[0]
res = {"rounds": rounds, "episodes": episodes, "baseline": base, "ring_probe_ms_per_lap_of_4": ring,
       "commits": [{"commit": c, "subject": subject(c),
                    **{mode: {"real_time_factor": v, "mean": mean(v), "ratio_to_baseline": mean(v) / mean(got[base][mode])}
                       for mode, v in got[c].items()}}
                   for c in commits]}
json.dump(res, open(out, "w"), indent=1)
print(f"wrote {out}")
PY
