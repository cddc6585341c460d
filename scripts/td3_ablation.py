"""TD3-CPG minus one of TD3's three changes to DDPG, five seeds each: which of them makes TD3-CPG
generalise worse than DDPG-CPG to far targets and cross-currents (docs/seeds.md)?

DDPG is TD3 minus all three (``TD3Config.ddpg``): twin critics, target-policy smoothing, the delayed
actor. Each variant here removes one, on td3-target's own line (``scripts/train_all.sh``), one seed
at a time as the seeds sweeps ran; the policy's sidecar records the hyperparameters it was trained
with (``config``). Then a sweep table per variant, so ``robofish seeds`` studies them beside the
others::

    PYTHONPATH=. .venv/bin/python scripts/td3_ablation.py --variant no-delay --seeds 0-4 --out runs/ablation-no-delay
    PYTHONPATH=. .venv/bin/python scripts/collect_seeds.py --sweeps runs/ablation-no-delay runs/ablation-no-smoothing \
        runs/ablation-one-critic --out reports/seed-policies/td3-ablations
    .venv/bin/robofish seeds --sweeps reports/seed-policies/still-water reports/seed-policies/td3-ablations \
        --protocol target-hard --save reports/seeds-ablation-target-hard.json

Not run by the tests (fifteen training runs, about 30 min on this machine).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from robofish_ros.apps.train import train
from robofish_ros.learning import train as training
from robofish_ros.learning.train import TrainArgs

#: each variant: what it changes in TD3Config (DDPG's value for that one change)
VARIANTS = {"no-delay": {"policy_delay": 1},
            "no-smoothing": {"policy_noise": 0.0, "noise_clip": 0.0},
            "one-critic": {"twin_critics": False}}
#: td3-target's line in scripts/train_all.sh
LINE = dict(task="target", algo="td3", episodes=1000, eval_every=100, n_step=1, threads=1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variant", choices=sorted(VARIANTS), required=True)
    ap.add_argument("--seeds", default="0-4", help="0-4 or 0,1,2")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    lo, sep, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi) + 1)) if sep else [int(s) for s in a.seeds.split(",")]
    change = VARIANTS[a.variant]
    plain = training.td3_config

    def td3_config(args):  # td3-target's hyperparameters with the one change
        return dataclasses.replace(plain(args), **change)

    training.td3_config = td3_config
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for s in seeds:
        run = out / f"run-target-td3-{a.variant}-s{s}"
        t0 = time.time()
        r = train(TrainArgs(**LINE, seed=s, out=str(run), force=True, progress=False))
        rows.append({"task": "target", "algo": f"td3-{a.variant}", "tag": "", "seed": s,
                     "best_score": r["best_validation_score"], "episodes": r["episodes"], "updates": r["updates"],
                     "wall_s": round(time.time() - t0, 1), "stop_reason": r["stop_reason"], "error": None,
                     "policy": str(run / "policy.safetensors"), "change": change})
        print(f"td3_ablation: {a.variant} seed {s}: best {r['best_validation_score']:.3f} in {rows[-1]['wall_s']:.0f} s",
              flush=True)
        (out / "sweep.json").write_text(json.dumps({"runs": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
