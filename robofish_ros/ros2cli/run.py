"""``ros2 run PKG EXECUTABLE [args...]``.

Executables of a package are looked up, in this order, as
  1. ``<prefix>/lib/PKG/*`` (executable files) of every ament prefix that indexes PKG
     (``AMENT_PREFIX_PATH``, plus this interpreter's prefix: a venv of ROS wheels is one), and
  2. the ``console_scripts`` entry points of the installed Python distribution named PKG
     (a ``pip install -e .`` of this project): the script next to ``sys.executable`` or in the
     interpreter's scripts directory, else the entry point run by this interpreter.
The process then becomes the executable (``exec``), so its exit code, its signals and its
``--ros-args ...`` are the executable's own.
"""

import argparse
import importlib.metadata
import os
import re
import shlex
import sys
import sysconfig
from pathlib import Path


def add_parser(commands):
    p = commands.add_parser("run", help="Run a package specific executable",
                            description="Run a package specific executable")
    p.add_argument("--prefix",
                   help="Prefix command, which should go before the executable. Command must be "
                        "wrapped in quotes if it contains spaces (e.g. --prefix 'gdb -ex run --args')")
    p.add_argument("package_name", help="Name of the ROS package")
    p.add_argument("executable_name", help="Name of the executable")
    p.add_argument("argv", nargs=argparse.REMAINDER,
                   help="Pass arbitrary arguments to the executable")
    p.set_defaults(func=main)


class PackageNotFound(LookupError):
    pass


def _ament_prefixes():
    seen = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) + [sys.prefix]:
        if prefix and prefix not in seen:
            seen.append(prefix)
    return [Path(p) for p in seen]


def _ament_executables(package):
    """``{name: [path]}`` of ``<prefix>/lib/PKG``, or None if no ament prefix knows PKG."""
    found = None
    for prefix in _ament_prefixes():
        if not (prefix / "share/ament_index/resource_index/packages" / package).is_file():
            continue
        found = {} if found is None else found
        libdir = prefix / "lib" / package
        if not libdir.is_dir():
            continue
        for root, dirs, files in os.walk(libdir):
            dirs[:] = sorted(d for d in dirs if not d.startswith(".") and d != "__pycache__")
            for f in sorted(files):
                path = Path(root) / f
                if os.access(path, os.X_OK):
                    found.setdefault(f, [str(path)])
    return found


def _normalize(name):
    return re.sub(r"[-_.]+", "_", name).lower()


def _script_dirs():
    dirs = [Path(sys.executable).parent]
    scripts = sysconfig.get_path("scripts")
    if scripts and Path(scripts) not in dirs:
        dirs.append(Path(scripts))
    return dirs


# runs a console_scripts entry point whose script is not installed next to the interpreter
_ENTRY_POINT_STUB = ("import functools, importlib, sys; sys.argv[0] = {name!r}; "
                     "sys.exit(functools.reduce(getattr, {attrs!r}, "
                     "importlib.import_module({module!r}))())")


def _python_executables(package):
    """``{name: command}`` of the console scripts of distribution PKG, or None if not installed."""
    for dist in importlib.metadata.distributions():
        if _normalize(dist.metadata["Name"] or "") != _normalize(package):
            continue
        out = {}
        for ep in dist.entry_points:
            if ep.group != "console_scripts":
                continue
            script = next((d / ep.name for d in _script_dirs() if (d / ep.name).is_file()), None)
            if script is not None and os.access(script, os.X_OK):
                out[ep.name] = [str(script)]
            else:
                module, _, attr = ep.value.partition(":")
                attrs = tuple((attr.split("[")[0].strip() or "main").split("."))
                out[ep.name] = [sys.executable, "-c", _ENTRY_POINT_STUB.format(
                    name=ep.name, module=module.strip(), attrs=attrs)]
        return out
    return None


def get_executables(package):
    """``{name: argv prefix}`` of the package's executables; PackageNotFound if it is unknown."""
    ament = _ament_executables(package)
    python = _python_executables(package)
    if ament is None and python is None:
        raise PackageNotFound(package)
    merged = dict(python or {})
    merged.update(ament or {})  # an ament install's lib/PKG wins over the interpreter's scripts
    return merged


def main(args):
    try:
        executables = get_executables(args.package_name)
    except PackageNotFound:
        return f"Package '{args.package_name}' not found"
    if args.executable_name not in executables:
        names = sorted(executables)
        listing = "\n".join(f"  {n}" for n in names) if names else "  (none)"
        return (f"No executable found: '{args.executable_name}' is not an executable of package "
                f"'{args.package_name}'. Available executables:\n{listing}")
    cmd = list(executables[args.executable_name]) + list(args.argv)
    if args.prefix:
        cmd = shlex.split(args.prefix) + cmd
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execvp(cmd[0], cmd)
    except OSError as e:
        return f"Failed to run '{cmd[0]}': {e}"
