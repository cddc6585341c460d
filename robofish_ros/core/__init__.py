"""ROS-free core: the batched fish model (dynamics, CPG, currents, obstacles, sensor) and tasks.

Nothing here imports rclpy; training, evaluation and the ROS nodes all call these functions.
"""

import os as _os

# numba's OpenMP layer shares libgomp with torch and raises torch's intra-op threads to numba's
# count after the first parallel batch (measured: a TD3 update went from 13 ms to 105 ms on two
# contended cores). The workqueue layer keeps the two thread pools apart.
_os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")
try:
    import numba as _numba

    _numba.config.THREADING_LAYER = _os.environ["NUMBA_THREADING_LAYER"]
except ImportError:  # pragma: no cover - numba is a hard dependency; keep import errors where they belong
    pass
