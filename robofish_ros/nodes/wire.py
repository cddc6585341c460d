"""The numbers the loop's arrays carry, packed and unpacked in one place (no rclpy here, so bag-eval
and tests use the same functions as the nodes).

``/fish/state``: t, then the body side ``layout.BODY_SIDE`` (x, y, psi unwrapped, u_r, v_r, r,
path length). ``/cpg/state``: t, then lambda, kappa, theta1_cmd, theta2_cmd (the inputs of the
period that ended at t), then the CPG side ``state[CPG_SIDE_START:CPG_SIDE_END]``. On the wire both
are ``std_msgs/Float64MultiArray`` with ``layout.data_offset`` 1 (``data[0]`` = t).
"""

from __future__ import annotations

import numpy as np

from ..core import layout as L

FISH_STATE_LEN = 1 + len(L.BODY_SIDE)
CPG_STATE_HEAD = ["t", "lambda", "kappa", "theta1_cmd", "theta2_cmd"]
CPG_STATE_LEN = len(CPG_STATE_HEAD) + L.CPG_SIDE_END - L.CPG_SIDE_START


def fish_row(S: np.ndarray) -> list[float]:
    return [float(S[i]) for i in L.BODY_SIDE]


def cpg_row(S: np.ndarray, INP: np.ndarray) -> list[float]:
    return [float(INP[L.IN_LAMBDA]), float(INP[L.IN_KAPPA]), float(INP[L.IN_CMD1]), float(INP[L.IN_CMD2]),
            *S[L.CPG_SIDE_START:L.CPG_SIDE_END].tolist()]


def states_from_rows(fish: np.ndarray, cpg: np.ndarray | None, direct: bool) -> tuple[np.ndarray, np.ndarray]:
    """(m, FISH_STATE_LEN) and (m, CPG_STATE_LEN) rows -> S (m, STATE_DIM), INP (m, INPUT_DIM).
    Either may be None (its side stays zero)."""
    rows = fish if fish is not None else cpg
    m = len(rows)
    S = np.zeros((m, L.STATE_DIM))
    INP = np.zeros((m, L.INPUT_DIM))
    INP[:, L.IN_MODE] = L.MODE_DIRECT if direct else L.MODE_CPG
    INP[:, L.IN_KAPPA] = 1.0
    if fish is not None:
        S[:, list(L.BODY_SIDE)] = np.asarray(fish, float)[:, 1:FISH_STATE_LEN]
    if cpg is not None:
        c = np.asarray(cpg, float)
        S[:, L.CPG_SIDE_START:L.CPG_SIDE_END] = c[:, len(CPG_STATE_HEAD):]
        INP[:, L.IN_LAMBDA], INP[:, L.IN_KAPPA] = c[:, 1], c[:, 2]
        INP[:, L.IN_CMD1], INP[:, L.IN_CMD2] = c[:, 3], c[:, 4]
    return S, INP
