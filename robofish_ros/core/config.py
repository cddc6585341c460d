"""Load the YAML parameter files of ``config/``.

Every leaf is ``{value, unit, why}``; :func:`load` returns the nested dict of values and keeps
units so packers can convert (deg -> rad). Errors name the file and the key.
"""

from __future__ import annotations

import copy
import os
import sys
from pathlib import Path
from typing import Any

import yaml

# libyaml's parser where PyYAML has it, with PyYAML's own safe constructor: the same values as
# yaml.safe_load wherever both read a file (test_config_schema.py), in a tenth of the time (0.4 s of every
# process's start, each node's included); libyaml also takes tabs where PyYAML refuses them, and its error
# messages are shorter (no excerpt of the line)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

CONFIG_FILES = ("fish", "cpg", "tasks", "sensor", "currents", "protocols")


class ConfigError(ValueError):
    """A configuration file or value is missing or malformed."""


def config_dir() -> Path:
    """Where the YAML files live: $ROBOFISH_CONFIG, else the source tree, else the installed share dir.

    A set ``ROBOFISH_CONFIG`` is used or refused, never skipped: a folder that does not exist or
    lacks a file is an error, not a silent fall back to the defaults.
    """
    env = os.environ.get("ROBOFISH_CONFIG")
    if env:
        d = Path(env).expanduser()
        if not d.is_dir():
            raise ConfigError(f"ROBOFISH_CONFIG={env}: {'not a folder' if d.exists() else 'no such folder'} "
                              f"(it must hold {', '.join(f + '.yaml' for f in CONFIG_FILES)}; unset it for the "
                              "defaults)")
        missing = [f"{f}.yaml" for f in CONFIG_FILES if not (d / f"{f}.yaml").is_file()]
        if missing:
            raise ConfigError(f"ROBOFISH_CONFIG={env}: the folder lacks {', '.join(missing)}")
        return d
    candidates = [
        Path(__file__).resolve().parents[2] / "config",
        Path(sys.prefix) / "share" / "robofish_ros" / "config",
    ]
    for c in candidates:
        if (c / "fish.yaml").is_file():
            return c
    raise ConfigError(f"no config directory with fish.yaml found; looked in {[str(c) for c in candidates]}")


def _strip(node: Any, path: str, units: dict) -> Any:
    if isinstance(node, dict) and "value" in node:
        if "unit" not in node:
            raise ConfigError(f"{path}: entry has a value but no 'unit'")
        units[path] = node["unit"]
        return node["value"]
    if isinstance(node, dict):
        return {k: _strip(v, f"{path}.{k}", units) for k, v in node.items()}
    raise ConfigError(f"{path}: expected a mapping or a {{value, unit, why}} entry, got {node!r}")


class Config:
    """Nested parameter values with dotted access: ``cfg['fish.geometry.body_length']``."""

    def __init__(self, values: dict, units: dict, directory: str | Path | None = None):
        self.values = values
        self.units = units
        #: the folder the values were read from (named in errors); None for values built in code
        self.directory = directory

    def __getitem__(self, key: str) -> Any:
        node: Any = self.values
        for part in key.split("."):
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(f"missing config key '{key}' (no '{part}')")
            node = node[part]
        return node

    def num(self, key: str) -> float:
        """A finite float, with an error that names the key. Ranges are the schema's alone
        (:mod:`.config_schema`, checked on load and on every override): no use site re-checks them,
        so there is one validator per value."""
        v = self[key]
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise ConfigError(f"config key '{key}' must be a number, got {v!r}") from None
        if f != f or f in (float("inf"), float("-inf")):
            raise ConfigError(f"config key '{key}' must be finite, got {v!r}")
        return f

    def override(self, key: str | dict, value: Any = None) -> "Config":
        """A copy with one value replaced (``override(key, value)``) or several at once
        (``override({key: value, ...})``, for changes that are only consistent together), for
        experiments and tests. The copy passes the same schema and cross-checks as the files
        (:func:`check`), so nothing reaches the model that config/*.yaml could not hold."""
        changes = key if isinstance(key, dict) else {key: value}
        new = Config(copy.deepcopy(self.values), dict(self.units), self.directory)
        for k, v in changes.items():
            self[k]  # raises if absent
            parts = k.split(".")
            node = new.values
            for p in parts[:-1]:
                node = node[p]
            node[parts[-1]] = v
        check(new.values, new.units, self.directory, overridden=tuple(changes))
        return new


def load(directory: str | Path | None = None) -> Config:
    d = Path(directory) if directory is not None else config_dir()
    values: dict = {}
    units: dict = {}
    for name in CONFIG_FILES:
        f = d / f"{name}.yaml"
        if not f.is_file():
            raise ConfigError(f"missing config file {f}")
        try:
            raw = yaml.load(f.read_text(), Loader=_LOADER)
        except yaml.YAMLError as e:
            raise ConfigError(f"{f}: not valid YAML: {e}") from None
        if not isinstance(raw, dict):
            raise ConfigError(f"{f}: top level must be a mapping")
        values[name] = _strip(raw, name, units)
    check(values, units, d)
    return Config(values, units, d)


def check(values: dict, units: dict, directory: str | Path | None, overridden: tuple = ()) -> None:
    """Refuse unknown keys and values outside :mod:`.config_schema`'s ranges: one message per bad key,
    naming file, key, value, range (and, after :meth:`Config.override`, the keys overridden)."""
    from .config_schema import problems

    bad = problems(values, units)
    if bad:
        lines = []
        for key, v, why in bad:
            name, rest = key.split(".", 1)
            shown = "" if v is None else f" = {v!r}:"
            file = name + ".yaml" if directory is None else Path(directory) / (name + ".yaml")
            lines.append(f"{file}: {rest}{shown} {why}")
        after = f" (after overriding {', '.join(overridden)})" if overridden else ""
        if len(lines) == 1:
            raise ConfigError(lines[0] + after)
        raise ConfigError(f"{len(lines)} config entries are refused{after}:\n  " + "\n  ".join(lines))


_DEFAULT: Config | None = None


def default() -> Config:
    global _DEFAULT
    if _DEFAULT is None:
        _DEFAULT = load()
    return _DEFAULT
