#!/usr/bin/env python3
"""Copy a training run's selected policy into the package as builtin:NAME.

    .venv/bin/python scripts/ship_policy.py td3-target runs/td3-target

Copies RUN/policy.pt and its sidecar to robofish_ros/policies/NAME.pt(.json) and RUN/eval.csv to
robofish_ros/policies/logs/NAME.eval.csv (the report's training curves). ``--command`` overrides
the sidecar's command when a run was stopped early and a shorter command reproduces it exactly.
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from robofish_ros.learning.policies import BUILTINS, POLICY_DIR  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("name", choices=[b for b in BUILTINS if b != "pid"])
    p.add_argument("run", type=Path)
    p.add_argument("--command", help="the command that reproduces this policy")
    p.add_argument("--note", help="a line for the sidecar (why the command differs, ...)")
    a = p.parse_args()
    src = a.run / "policy.pt"
    side = json.loads(Path(str(src) + ".json").read_text())
    if a.command:
        side["command_run"] = side.get("command")
        side["command"] = a.command
    if a.note:
        side["note"] = a.note
    side["name"] = a.name
    POLICY_DIR.mkdir(exist_ok=True)
    (POLICY_DIR / "logs").mkdir(exist_ok=True)
    shutil.copyfile(src, POLICY_DIR / f"{a.name}.pt")
    (POLICY_DIR / f"{a.name}.pt.json").write_text(json.dumps(side, indent=2))
    shutil.copyfile(a.run / "eval.csv", POLICY_DIR / "logs" / f"{a.name}.eval.csv")
    print(f"shipped {src} as builtin:{a.name} ({(POLICY_DIR / f'{a.name}.pt').stat().st_size // 1024} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
