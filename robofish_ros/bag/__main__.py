"""``python -m robofish_ros.bag check|recover|info FOLDER...``: check, recover or summarize bag folders."""

import argparse
import sys

from . import BagError, check_bag, recover


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m robofish_ros.bag", description=__doc__)
    ap.add_argument("command", choices=("check", "recover", "info"))
    ap.add_argument("folders", nargs="+")
    a = ap.parse_args(argv)
    rc = 0
    for folder in a.folders:
        try:
            if a.command == "recover":
                print(recover(folder))
            else:
                info = check_bag(folder)
                print(info if a.command == "info" else f"{folder}: ok, {info.message_count} messages")
        except BagError as e:
            print(f"error: {e}", file=sys.stderr)
            rc = 1
    return rc


if __name__ == "__main__":
    sys.exit(main())
