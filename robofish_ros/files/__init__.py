"""Files layer, the lowest (standard library and numpy only): how robofish writes what it keeps.

:mod:`.atomic`: a crash never leaves half a file (write to a temp file, rename it over the target),
and JSON values that stay strict (no NaN / Infinity). :mod:`.rundir`: an output folder is claimed
by one command at a time (a lock, a manifest, and never a silent overwrite). Every layer above
uses them; they import nothing else of the project.
"""

from .atomic import atomic_write, json_default, json_safe

__all__ = ["atomic_write", "json_default", "json_safe"]
