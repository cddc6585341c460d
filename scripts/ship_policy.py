#!/usr/bin/env python3
"""Copy a training run's selected policy into the package as builtin:NAME.

    .venv/bin/python scripts/ship_policy.py td3-target runs/td3-target

Copies RUN/policy.safetensors and its sidecar to robofish_ros/policies/NAME.safetensors(.json)
and RUN/eval.csv to robofish_ros/policies/logs/NAME.eval.csv (the report's training curves).
``--command`` overrides the sidecar's command when a run was stopped early and a shorter command
reproduces it exactly. A run from before the safetensors format (RUN/policy.pt) is refused with
the command that converts it. The shipped file is checked by loading it as builtin:NAME.
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from robofish_ros.control import BUILTINS, POLICY_DIR, load_policy  # noqa: E402
from robofish_ros.control import policy_file as pf  # noqa: E402
from robofish_ros.files.atomic import atomic_write  # noqa: E402


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("name", choices=[b for b in BUILTINS if b != "pid"])
    p.add_argument("run", type=Path)
    p.add_argument("--command", help="the command that reproduces this policy")
    p.add_argument("--note", help="a line for the sidecar (why the command differs, ...)")
    a = p.parse_args()
    src = a.run / f"policy{pf.SUFFIX}"
    if not src.is_file() and (a.run / "policy.pt").is_file():
        print(f"ship_policy: {a.run} holds a torch policy.pt; convert it first: {pf.convert_hint(a.run / 'policy.pt')}",
              file=sys.stderr)
        return 2
    pf.check_file(src)
    side = pf.read_sidecar(src)
    if a.command:
        side["command_run"] = side.get("command")
        side["command"] = a.command
    if a.note:
        side["note"] = a.note
    side["name"] = a.name
    dst = POLICY_DIR / f"{a.name}{pf.SUFFIX}"
    (POLICY_DIR / "logs").mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    atomic_write(pf.sidecar_path(dst), lambda f: f.write(json.dumps(side, indent=2).encode()))
    shutil.copyfile(a.run / "eval.csv", POLICY_DIR / "logs" / f"{a.name}.eval.csv")
    load_policy(f"builtin:{a.name}")  # the shipped pair loads (dims, task, tensor shapes)
    print(f"shipped {src} as builtin:{a.name} ({dst.stat().st_size // 1024} KiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
