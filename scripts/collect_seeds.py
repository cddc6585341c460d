"""Copy every seed's policy of one or more sweeps into a folder of their own, with a sweep table that
points at the copies, so a seeds study can be re-evaluated from committed files alone:

    PYTHONPATH=. .venv/bin/python scripts/collect_seeds.py --sweeps runs/seeds-cpg-still runs/seeds-ppo-still \
        runs/seeds-nocpg-still --out reports/seed-policies/still-water
    .venv/bin/robofish seeds --sweeps reports/seed-policies/still-water --protocol target-hard \
        --save reports/seeds-target-hard.json

Each policy becomes OUT/ALGO-sSEED.safetensors with its sidecar; OUT/sweep.json holds the sweep rows
(seed, algo, training figures) with ``policy`` pointing at the copy. A row without a policy, a file
that would be overwritten with other bytes, or two rows of one algo and seed are refused.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path


def collect(sweeps: list[str], out: Path, suffix: str = "", checkpoint: str = "selected") -> list[dict]:
    """``suffix`` names the learners apart (``-current``: the runs trained in currents, ``td3-current``);
    ``checkpoint`` 'last' takes each run's final checkpoint (``last.safetensors`` beside its selected policy)
    instead, as learner ALGO-last."""
    if checkpoint == "last":
        suffix += "-last"
    out.mkdir(parents=True, exist_ok=True)
    rows, seen = [], set()
    for d in sweeps:
        table = Path(d) / "sweep.json"
        if not table.is_file():
            raise SystemExit(f"collect_seeds: {d}: no sweep.json")
        for r in json.loads(table.read_text())["runs"]:
            if r.get("error") or not r.get("policy"):
                raise SystemExit(f"collect_seeds: {table}: {r.get('algo')} seed {r.get('seed')} has no policy")
            r = {**r, "algo": r["algo"] + suffix}
            key = (r["algo"], r.get("tag") or "", r["seed"])
            if key in seen:
                raise SystemExit(f"collect_seeds: {r['algo']} seed {r['seed']} is in two sweeps")
            seen.add(key)
            src = Path(r["policy"])
            if checkpoint == "last":
                src = src.with_name("last.safetensors")
                if not src.is_file():
                    raise SystemExit(f"collect_seeds: {table}: {r['algo']} seed {r['seed']} kept no {src.name}")
                r["checkpoint"] = "last"
            name = f"{r['algo']}{'-' + r['tag'] if r.get('tag') else ''}-s{r['seed']}.safetensors"
            for a, b in ((src, out / name), (Path(str(src) + ".json"), out / (name + ".json"))):
                if b.exists() and b.read_bytes() != a.read_bytes():
                    raise SystemExit(f"collect_seeds: {b} exists with other contents; not overwritten")
                shutil.copyfile(a, b)
            rows.append({**{k: v for k, v in r.items() if k != "policy"}, "policy": str(out / name),
                         "trained_by": str(table)})
    (out / "sweep.json").write_text(json.dumps({"runs": rows, "collected_from": sweeps}, indent=1) + "\n")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sweeps", nargs="+", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--suffix", default="", help="appended to every learner's name (e.g. -current)")
    ap.add_argument("--checkpoint", choices=("selected", "last"), default="selected",
                    help="each run's selected policy (default), or its final checkpoint (learner ALGO-last)")
    a = ap.parse_args(argv)
    rows = collect(a.sweeps, Path(a.out), a.suffix, a.checkpoint)
    print(f"collect_seeds: {len(rows)} policies into {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
