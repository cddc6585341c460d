#!/usr/bin/env bash
# Retrain every shipped policy with the command recorded in its sidecar, then ship it: each run
# writes runs/NAME/policy.safetensors (+ .json sidecar), which ship_policy.py copies to
# robofish_ros/policies/NAME.safetensors(.json).
# About 50 min on a 2-core CPU machine (the obstacle run alone ~25), one run at a time. Training is deterministic per seed.
#   bash scripts/train_all.sh            all six
#   bash scripts/train_all.sh td3-target only the named ones
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_venv.sh
R=.venv/bin/robofish
# The target-task TD3/DDPG runs use `robofish train`'s defaults (32 fish, 1 update per 8 transitions,
# lr 1e-3, the Polyak-averaged actor: README, "Training speed") with one-step returns (--n-step 1: the
# shipped policies were trained before n-step returns became the default; the paper's TD3). The obstacle task keeps the paper's
# settings (PAPER): on the default recipe it had 0.5 % validation success after 1000 episodes
# (12 % at 750), where these reach 92 % by 750; 2000 episodes, validated every 125, because the
# validation score swings (0.99 at 625, 0.40 at 1125, 1.00 at 2000: the shipped one). PPO keeps its own batch. One thread each,
# so that two of these can run at once on two cores (the results do not depend on it).
PAPER="--num-fish 8 --utd 0.5 --lr 3e-4 --deploy online --n-step 1"
declare -A CMD=(
  [td3-target]="--task target --algo td3 --episodes 1000 --eval-every 100 --n-step 1"
  [ddpg-target]="--task target --algo ddpg --episodes 1000 --eval-every 100 --threads 1 --n-step 1"
  [ppo-target]="--task target --algo ppo --num-fish 16 --utd 0.5 --threads 1 --episodes 5000 --eval-every 250"
  [td3nocpg-target]="--task target --algo td3-nocpg --episodes 1000 --eval-every 100 --threads 1 --n-step 1"
  [td3-obstacle]="--task obstacle --algo td3 --episodes 2000 --eval-every 125 $PAPER --threads 1 --seed 0"
  [td3-station]="--task station --algo td3 --episodes 2000 --eval-every 100 --threads 1 --n-step 1"
  [td3-target-current]="--task target --algo td3 --episodes 400 --eval-every 100 --train-currents cross --threads 1"
)
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(td3-target ddpg-target ppo-target td3nocpg-target td3-obstacle td3-station)
for n in "${names[@]}"; do
  [ -n "${CMD[$n]:-}" ] || { echo "train_all: unknown policy '$n'" >&2; exit 2; }
  # shellcheck disable=SC2086
  $R train ${CMD[$n]} --out "runs/$n" --force
  .venv/bin/python scripts/ship_policy.py "$n" "runs/$n"
done
