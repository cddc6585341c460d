#!/usr/bin/env python3
"""How much one station policy's stay ratio moves between draws of the same protocol: each policy on
``constant`` and ``gust`` at each protocol seed (100 episodes a draw, config/protocols.yaml).

    python scripts/station_draws.py --policy OLD.safetensors --policy builtin:td3-station \\
        --seeds 0,1,2,3,5,6,100,1100 --save reports/station_probes/draws.json

Seeds 100 and 1100 are the training run's two validation draws (``robofish train``'s ``--eval-seed`` and the
selection rule's second draw); the others are draws no training run validates on (4 is left out of the default
list only to keep it short). Each policy is named with its file's SHA-256, so an older shipped file (``git show
COMMIT:robofish_ros/policies/td3-station.safetensors > OLD.safetensors``, and its ``.json``) is identified
as such. Prints a table, then the JSON (``--save``: into that file too).
"""
import argparse
import hashlib
import json

import numpy as np

from robofish_ros.control.loading import resolve_path
from robofish_ros.evaluation.evaluate import evaluate
from robofish_ros.learning.io import code_version
from robofish_ros.learning.train import CONFIRM_SEED_OFFSET, TrainArgs

PROTOCOLS = ("constant", "gust")
VALIDATION_SEEDS = (TrainArgs.eval_seed, TrainArgs.eval_seed + CONFIRM_SEED_OFFSET)

ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
ap.add_argument("--policy", action="append", required=True, help="a policy file or builtin:NAME (repeatable)")
ap.add_argument("--label", action="append", help="a name for each --policy, in order (default: the spec)")
ap.add_argument("--seeds", default="0,1,2,3,5,6,100,1100", help="protocol seeds, comma-separated")
ap.add_argument("--save", help="write the JSON here")
a = ap.parse_args()
seeds = [int(s) for s in a.seeds.split(",")]
labels = a.label or a.policy
if len(labels) != len(a.policy):
    ap.error(f"--label: {len(labels)} given for {len(a.policy)} --policy")
res = {"command": "python scripts/station_draws.py " + " ".join(
    [f"--policy {p}" for p in a.policy] + [f"--label {x!r}" for x in (a.label or [])] + [f"--seeds {a.seeds}"]),
    "code_version": code_version(), "seeds": seeds, "validation_seeds": list(VALIDATION_SEEDS), "policies": []}
for spec, label in zip(a.policy, labels):
    sha = hashlib.sha256(resolve_path(spec).read_bytes()).hexdigest()
    row = {"label": label, "policy": spec, "sha256": sha, "protocols": {}}
    for p in PROTOCOLS:
        per = {str(s): evaluate(p, spec, seed=s)[1]["stay_ratio_mean"] for s in seeds}
        unseen = [v for s, v in per.items() if int(s) not in VALIDATION_SEEDS]
        row["protocols"][p] = {"stay_ratio_by_seed": per, "unseen_mean": float(np.mean(unseen)) if unseen else None,
                               "unseen_min": min(unseen) if unseen else None,
                               "unseen_max": max(unseen) if unseen else None}
        print(f"{label:<28} {p:<9} " + "  ".join(f"{s}: {100 * v:5.1f}" for s, v in per.items())
              + (f"   unseen mean {100 * row['protocols'][p]['unseen_mean']:.1f} %" if unseen else ""), flush=True)
    res["policies"].append(row)
text = json.dumps(res, indent=1)
if a.save:
    with open(a.save, "w") as f:
        f.write(text + "\n")
print(text)
