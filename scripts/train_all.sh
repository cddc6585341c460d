#!/usr/bin/env bash
# Retrain every shipped policy with the command recorded in its sidecar, then ship it: each run
# writes runs/NAME/policy.safetensors (+ .json sidecar), which ship_policy.py copies to
# robofish_ros/policies/NAME.safetensors(.json). The model is the default one: the torque-limited servo
# (config/fish.yaml: joint_actuator.envelope 2). Each run's checkpoint is chosen by the
# selection rule (a validation score confirmed on a second, independent draw: docs/training.md).
# Time: measured per task by `robofish bench train --task ...` (docs/training.md, "How long each takes").
# Training is deterministic per seed: two lines at once (-j 2, the default: one per core) ship the same
# files, byte for byte, as one at a time (-j 1), which is how each line's own time is measured.
#   bash scripts/train_all.sh                 all six, two at a time
#   bash scripts/train_all.sh -j 1 td3-target only the named ones, one at a time
# Each line's output goes to runs/NAME.log; a line per start and end here.
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS=2
if [ "${1:-}" = "-j" ]; then
  [[ "${2:-}" =~ ^[1-9][0-9]*$ ]] || { echo "train_all: -j needs a whole number of jobs >= 1, got '${2:-}'" >&2; exit 2; }
  JOBS=$2
  shift 2
fi
bash scripts/setup_venv.sh
R=.venv/bin/robofish
# Every TD3/DDPG run uses `robofish train`'s defaults (32 fish, 1 update per 8 transitions, lr 1e-3, the
# Polyak-averaged actor: docs/performance.md) with one-step returns (--n-step 1, the paper's TD3), except
# the runs trained in currents (*-current), which keep the default 3-step returns as td3-target-current did. On the
# obstacle task the default 3-step returns do not learn (0.5 % validation success after 1000 episodes);
# with one-step returns the same recipe reaches a confirmed 0.99 at ~1500 episodes,
# where the paper's settings (8 fish, 0.5 updates per transition, lr 3e-4, the online actor) took 2000
# episodes and ~40 min. The obstacle and station runs stop at their validation bar (--stop-score: obstacle
# 0.99, each of circle and rectangles at least 0.98, because a checkpoint at the mean of the shipped bars,
# 0.95, was measured at 92 % on the circle benchmark with 7 % collisions; station 0.975, just under the
# mean of the stay ratios asked for on seeds a policy never saw, 97 % constant and 99 % gust, and the gust's
# lower 95 % bound at 99 % on both validation draws, --stop-aims, since the score alone stopped at a policy
# below 99 % in gusts on unseen draws: docs/training.md). PPO keeps its own batch. One thread each, so that two of these can run at once on two
# cores (the results do not depend on it).
declare -A CMD=(
  [td3-target]="--task target --algo td3 --episodes 1000 --eval-every 100 --n-step 1 --threads 1"
  [ddpg-target]="--task target --algo ddpg --episodes 1000 --eval-every 100 --threads 1 --n-step 1"
  [ppo-target]="--task target --algo ppo --num-fish 16 --utd 0.5 --threads 1 --episodes 5000 --eval-every 250"
  [td3nocpg-target]="--task target --algo td3-nocpg --episodes 1000 --eval-every 100 --threads 1 --n-step 1"
  [td3-obstacle]="--task obstacle --algo td3 --episodes 3000 --eval-every 100 --n-step 1 --threads 1 --seed 0 --stop-score 0.99"
  [td3-station]="--task station --algo td3 --episodes 2000 --eval-every 100 --threads 1 --n-step 3 --stop-score 0.975 --stop-aims gust=0.99"
  [td3-target-current]="--task target --algo td3 --episodes 400 --eval-every 100 --train-currents cross --threads 1"
  # the other learners trained with currents for a fair comparison on target-current: td3-target-current's
  # command with another --algo, TD3 without CPG with its still-water budget (1000 episodes: 400 reach a
  # confirmed 0.83 only), PPO with ppo-target's own batch and budget
  [ddpg-target-current]="--task target --algo ddpg --episodes 400 --eval-every 100 --train-currents cross --threads 1"
  [td3nocpg-target-current]="--task target --algo td3-nocpg --episodes 1000 --eval-every 100 --train-currents cross --threads 1"
  [ppo-target-current]="--task target --algo ppo --num-fish 16 --utd 0.5 --threads 1 --episodes 5000 --eval-every 250 --train-currents cross"
)
names=("$@")
# the longest first, so that two at a time end together (times: docs/training.md)
[ ${#names[@]} -gt 0 ] || names=(td3-obstacle ppo-target td3-target td3nocpg-target ddpg-target td3-station)
for n in "${names[@]}"; do
  [ -n "${CMD[$n]:-}" ] || { echo "train_all: unknown policy '$n'" >&2; exit 2; }
done
mkdir -p runs
line() {  # train one line and ship it; its output in runs/NAME.log
  local n=$1 t0=$SECONDS
  echo "train_all: $n started (log runs/$n.log)"
  # shellcheck disable=SC2086
  if $R train ${CMD[$n]} --out "runs/$n" --force --no-progress > "runs/$n.log" 2>&1 &&
     .venv/bin/python scripts/ship_policy.py "$n" "runs/$n" >> "runs/$n.log" 2>&1; then
    echo "train_all: $n shipped in $(( SECONDS - t0 )) s: $(grep -m1 '^train ' "runs/$n.log" || true)"
  else
    echo "train_all: $n FAILED after $(( SECONDS - t0 )) s; its log, runs/$n.log, ends:" >&2
    tail -5 "runs/$n.log" >&2
    touch "$FAILED/$n"
    return 1
  fi
}
FAILED=$(mktemp -d)  # one file per line that failed (a background job's status is easy to lose)
trap 'rm -rf "$FAILED"' EXIT
trap 'kill $(jobs -p) 2>/dev/null; wait; exit 130' INT
trap 'kill $(jobs -p) 2>/dev/null; wait; exit 143' TERM
t_all=$SECONDS
for n in "${names[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do
    wait -n || true
  done
  line "$n" &
done
wait
failed=$(ls "$FAILED")
echo "train_all: ${#names[@]} line(s) in $(( SECONDS - t_all )) s, $JOBS at a time${failed:+; FAILED: $failed}"
[ -z "$failed" ]
