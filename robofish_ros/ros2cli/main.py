"""The ``ros2`` command: the real ros2cli where it is installed, else this stand-in.

The stand-in covers ``run``, ``topic``, ``node``, ``param`` and ``bag`` on rclpy's graph API, the
installed message packages and robofish_ros.bag (see docs/ros2cli.md). ``ROBOFISH_ROS2CLI_STANDIN=1``
forces the stand-in even where ros2cli is importable.
"""

import argparse
import importlib.util
import os
import sys
from pathlib import Path

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports a Ctrl-C'd command


def _real_ros2cli():
    """ros2cli's own ``main`` when the real package is importable (not this stand-in)."""
    if os.environ.get("ROBOFISH_ROS2CLI_STANDIN", "") not in ("", "0"):
        return None
    try:
        spec = importlib.util.find_spec("ros2cli")
    except (ImportError, ValueError):
        return None
    if spec is None or (spec.origin and Path(spec.origin).resolve().is_relative_to(
            Path(__file__).resolve().parent)):
        return None
    from ros2cli.cli import main as real_main

    return real_main


def _is_external_shutdown(error):
    executors = sys.modules.get("rclpy.executors")
    return executors is not None and isinstance(error, executors.ExternalShutdownException)


def build_parser():
    from robofish_ros.ros2cli import bag, node, param, run, topic

    parser = argparse.ArgumentParser(
        prog="ros2",
        description="ros2 is an extensible command-line tool for ROS 2 "
                    "(robofish_ros stand-in: run, topic, node, param, bag).",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--use-python-default-buffering", action="store_true", default=False,
        help="Do not force line buffering in stdout and instead use the python default buffering")
    commands = parser.add_subparsers(
        title="Commands", dest="_command",
        metavar="Call `ros2 <command> -h` for more detailed usage.")
    for module in (bag, node, param, run, topic):
        module.add_parser(commands)
    parser.set_defaults(func=lambda args: parser.print_help() or 0)
    return parser


def main(argv=None):
    real = _real_ros2cli()
    if real is not None:
        return real()

    args = build_parser().parse_args(argv)
    if not args.use_python_default_buffering and hasattr(sys.stdout, "reconfigure"):
        sys.stdout.reconfigure(line_buffering=True)  # each echoed message leaves at once
    try:
        rc = args.func(args)
    except KeyboardInterrupt:
        rc = EXIT_INTERRUPTED
    except BrokenPipeError:  # `ros2 topic echo ... | head`
        sys.stderr.close()
        rc = 0
    except Exception as e:
        if _is_external_shutdown(e):  # Ctrl-C, seen by rclpy's signal handler first
            rc = EXIT_INTERRUPTED
        elif isinstance(e, RuntimeError):
            rc = str(e)
        else:
            raise
    if isinstance(rc, str):
        print(rc, file=sys.stderr)
        rc = 1
    return rc or 0


if __name__ == "__main__":
    sys.exit(main())
