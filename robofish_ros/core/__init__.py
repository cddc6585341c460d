"""ROS-free core: the batched fish model (dynamics, CPG, currents, obstacles, sensor) and tasks.

Nothing here imports rclpy; training, evaluation and the ROS nodes all call these functions.
"""

import os as _os

# numba's OpenMP layer shares libgomp with torch and raises torch's intra-op threads to numba's
# count after the first parallel batch (measured: a TD3 update went from 13 ms to 105 ms on two
# contended cores). The workqueue layer keeps the two thread pools apart.
_os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")


def _numba_cache_dir() -> str:
    """A numba cache folder keyed by the hash of this package's core sources.

    numba's ``cache=True`` re-validates a function against its own file only: a kernel that inlines
    a function (or index constant) from another module keeps its stale machine code after that
    module changes. Seen here: an edited gust current kept the old pulse times in the compiled
    integrator. Keying the folder by every core source makes any edit a fresh compile.
    """
    import hashlib
    from pathlib import Path

    here = Path(__file__).resolve().parent
    h = hashlib.sha1()
    for f in sorted(here.glob("*.py")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    key = "numba-" + h.hexdigest()[:16]
    for base in (here / "__pycache__", Path.home() / ".cache" / "robofish_ros"):
        try:
            base.mkdir(parents=True, exist_ok=True)
            probe = base / key
            probe.mkdir(exist_ok=True)
            if _os.access(probe, _os.W_OK):
                return str(probe)
        except OSError:
            continue
    return ""


try:
    import numba as _numba

    _numba.config.THREADING_LAYER = _os.environ["NUMBA_THREADING_LAYER"]
    if not _os.environ.get("NUMBA_CACHE_DIR"):
        _numba.config.CACHE_DIR = _numba_cache_dir()
except ImportError:  # pragma: no cover - numba is a hard dependency; keep import errors where they belong
    pass
