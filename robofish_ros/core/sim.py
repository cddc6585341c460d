"""Batched simulator: state arrays in, state arrays out (N = 1 is the same code).

``FishModel`` bundles the packed parameters with the functions a caller needs: initial
states, a control-period step, and the observation helpers (f_hat, A_hat, joint angles).
It holds no episode state, so an environment, an evaluation loop and a ROS node can share one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import config as _config
from . import layout
from . import params
from .cpg import joint_angles_batch
from .integrator import (FLAGS_ALL, advance, advance_time, body_advance_one, cpg_advance_one, cpg_rhs,
                         current_forecast_one, servo_kinematics)
from .joint_meter import advance_measured


@dataclass(frozen=True)
class FishModel:
    P: np.ndarray
    dt: float
    cin0: float

    @classmethod
    def from_config(cls, cfg: _config.Config | None = None) -> "FishModel":
        c = cfg if cfg is not None else _config.default()
        return cls(P=params.pack(c), dt=c.num("fish.integration.dt"), cin0=c.num("cpg.initial.cin_left"))

    # ---------------------------------------------------------------- state
    def initial_state(self, n: int = 1, x=0.0, y=0.0, psi=0.0) -> np.ndarray:
        """Fish at rest at (x, y, psi); the CPG starts from its asymmetric seed (left CIN > 0)."""
        S = np.zeros((n, layout.STATE_DIM))
        S[:, layout.X] = x
        S[:, layout.Y] = y
        S[:, layout.PSI] = psi
        S[:, layout.cpg_index(0, 0, 0)] = self.cin0
        S[:, layout.cpg_index(1, 0, 0)] = self.cin0
        # MNs at their resting potential beta A: the rectifier of eq. 19 is never at its kink,
        # so the joint rates are continuous from t = 0 (and RK4 keeps its order)
        rest = self.P[params.P_BETA] * self.P[params.P_AMP]
        for j in range(2):
            for side in range(2):
                S[:, layout.cpg_index(j, side, 2)] = rest
        return S

    @staticmethod
    def inputs(n: int, lam=0.0, kappa=1.0, mode=layout.MODE_CPG, cmd1=0.0, cmd2=0.0) -> np.ndarray:
        INP = np.zeros((n, layout.INPUT_DIM))
        INP[:, layout.IN_LAMBDA] = lam
        INP[:, layout.IN_KAPPA] = kappa
        INP[:, layout.IN_MODE] = mode
        INP[:, layout.IN_CMD1] = cmd1
        INP[:, layout.IN_CMD2] = cmd2
        return INP

    # ----------------------------------------------------------------- step
    def advance(self, S, T, INP, CP, n_steps: int, flags: int = FLAGS_ALL) -> None:
        """In place: integrate every fish n_steps physics steps with inputs held constant."""
        if not (INP[:, layout.IN_KAPPA] > 0.0).all():
            raise ValueError("frequency gain kappa must be > 0 for every fish")
        advance(S, T, self.dt, int(n_steps), INP, CP, self.P, flags)

    def advance_measured(self, S, T, INP, CP, n_steps: int, J: np.ndarray, flags: int = FLAGS_ALL) -> None:
        """``advance`` (the same states, to the bit) that also accumulates each fish's joint rates, torques
        and power into J (N, ``joint_meter.JOINT_STATS_DIM``): :func:`core.joint_meter.advance_measured`."""
        if not (INP[:, layout.IN_KAPPA] > 0.0).all():
            raise ValueError("frequency gain kappa must be > 0 for every fish")
        advance_measured(S, T, self.dt, int(n_steps), INP, CP, self.P, flags, J)

    def step(self, state: np.ndarray, t: float, inp: np.ndarray, cp: np.ndarray, n_steps: int) -> tuple[np.ndarray, float]:
        """Single-fish, functional form for nodes: (state, t) -> (new state, new t)."""
        S = np.array(state, dtype=np.float64).reshape(1, layout.STATE_DIM)
        T = np.array([float(t)])
        self.advance(S, T, np.asarray(inp, dtype=np.float64).reshape(1, -1),
                     np.asarray(cp, dtype=np.float64).reshape(1, -1), n_steps)
        return S[0], float(T[0])

    # ------------------------------------------- the split, one fish (the nodes call these)
    def cpg_period(self, state: np.ndarray, inp: np.ndarray, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        """Controller side of one control period: (new state, K) with K (4 n_steps + 1, CMD_DIM) the joint
        commands (c, c', c'' of both joints) at every RK4 stage and at the period's end. Only the
        controller-side entries of state matter."""
        inp = np.asarray(inp, dtype=np.float64).reshape(layout.INPUT_DIM)
        if not inp[layout.IN_KAPPA] > 0.0:
            raise ValueError("frequency gain kappa must be > 0")
        s = np.array(state, dtype=np.float64).reshape(layout.STATE_DIM)
        K = np.empty((4 * int(n_steps) + 1, layout.CMD_DIM))
        cpg_advance_one(s, self.dt, int(n_steps), inp, self.P, K)
        return s, K

    def current_period(self, cp: np.ndarray, t: float, n_steps: int) -> np.ndarray:
        """World current at the 2 n_steps + 1 half-step times of a control period starting at t: (2n+1, 2)."""
        F = np.empty((2 * int(n_steps) + 1, 2))
        current_forecast_one(np.asarray(cp, dtype=np.float64).reshape(layout.CURRENT_DIM), float(t), self.dt,
                             int(n_steps), self.P, F)
        return F

    def body_period(self, state: np.ndarray, t: float, K: np.ndarray, F: np.ndarray, n_steps: int,
                    flags: int = FLAGS_ALL, mode: float = layout.MODE_CPG) -> tuple[np.ndarray, float]:
        """Plant side of one control period (servos, body, tail filters) driven by K (cpg_period) and F
        (current_period), ``mode`` the episode's drive (``layout.MODE_*``): (new state, t)."""
        n = int(n_steps)
        # fresh writable C arrays: one compiled signature whatever the caller hands in (a read-only
        # view of a message buffer would make numba compile a second one, seconds into an episode)
        K = np.array(K, dtype=np.float64, order="C").reshape(4 * n + 1, layout.CMD_DIM)
        F = np.array(F, dtype=np.float64, order="C").reshape(2 * n + 1, 2)
        s = np.array(state, dtype=np.float64).reshape(layout.STATE_DIM)
        t1 = body_advance_one(s, float(t), self.dt, n, K, F, self.P, int(flags), float(mode))
        return s, float(t1)

    def servo_state(self, state: np.ndarray, command: np.ndarray, mode: float) -> np.ndarray:
        """(theta1, theta2, theta1', theta2') the servos measure at this plant state under the commands
        ``command`` (a row of cpg_period's K: the period's last row for the state it ends in)."""
        s = np.ascontiguousarray(state, dtype=np.float64).reshape(layout.STATE_DIM)
        c = np.ascontiguousarray(command, dtype=np.float64).reshape(layout.CMD_DIM)
        return np.array(servo_kinematics(s, c, float(mode), self.P, np.zeros(layout.STATE_DIM)))

    def period_end_time(self, t: float, n_steps: int) -> float:
        """t after n_steps physics steps, accumulated exactly as the integrators accumulate it."""
        return float(advance_time(float(t), self.dt, int(n_steps)))

    def joint_kinematics(self, state: np.ndarray, inp: np.ndarray) -> np.ndarray:
        """(theta1, theta2, dtheta1, dtheta2) of one fish at this state under these inputs: the servos'."""
        ds = np.zeros(layout.STATE_DIM)
        s = np.ascontiguousarray(state, dtype=np.float64).reshape(layout.STATE_DIM)
        inp = np.asarray(inp, dtype=np.float64).reshape(layout.INPUT_DIM)
        c = np.array(cpg_rhs(s, inp, self.P, ds))
        return np.array(servo_kinematics(s, c, inp[layout.IN_MODE], self.P, ds))

    # ------------------------------------------------------------ read-outs
    def joint_angles(self, S: np.ndarray, INP: np.ndarray | None = None) -> np.ndarray:
        """(N, 2) joint angles in rad: from the CPG, or the servo state in direct mode."""
        if INP is None:
            INP = self.inputs(S.shape[0])
        return joint_angles_batch(np.ascontiguousarray(S), np.ascontiguousarray(INP), self.P)

    @staticmethod
    def beat_amplitude(S: np.ndarray) -> np.ndarray:
        """A_hat: tail-tip lateral amplitude estimate, sqrt(2 var), m."""
        return np.sqrt(2.0 * np.maximum(S[:, layout.TIP_VAR2], 0.0))

    @staticmethod
    def beat_frequency(S: np.ndarray) -> np.ndarray:
        """f_hat: RMS(tip speed) / RMS(tip deviation) / 2 pi, Hz (exact for a sinusoid)."""
        var = S[:, layout.TIP_VAR2]
        ok = var > 1e-8
        f = np.zeros(S.shape[0])
        f[ok] = np.sqrt(np.maximum(S[ok, layout.TIPV_SQ2], 0.0) / var[ok]) / (2.0 * math.pi)
        return f

    @staticmethod
    def ground_velocity_body(S: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Body-frame velocity over ground nu = nu_r + R(psi)^T V_c, (N, 2); current: (N, 2) world."""
        c, s = np.cos(S[:, layout.PSI]), np.sin(S[:, layout.PSI])
        return np.stack([S[:, layout.U] + c * current[:, 0] + s * current[:, 1],
                         S[:, layout.V] - s * current[:, 0] + c * current[:, 1]], axis=1)
