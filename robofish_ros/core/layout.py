"""Index layout of the coupled state, the per-fish inputs and the current parameters.

One fish's state is a flat float64 vector of ``STATE_DIM``; a batch is ``(N, STATE_DIM)``.
Body velocities are stored *relative to the water* (nu_r, Fossen's irrotational-current form).
"""

# --- body (world pose, body-frame velocity relative to the water)
X, Y, PSI, U, V, R = 0, 1, 2, 3, 4, 5
# --- CPG: for joint j in {0, 1}, side s in {0: left, 1: right}: CIN, LIN, MN
CPG0 = 6
N_CPG = 12


def cpg_index(joint: int, side: int, neuron: int) -> int:
    """neuron: 0 CIN, 1 LIN, 2 MN."""
    return CPG0 + joint * 6 + side * 3 + neuron


SN_L, SN_R = 18, 19           # sensory neurons
SERVO1, SERVO2 = 20, 21       # joint servos (core/actuator.py), rad: direct drive their angle, CPG their lag behind theta_j
YDOT_LP = 22                  # low-pass lateral tail-tip speed, m/s (observation y_dot_tail)
TIP_MEAN = 23                 # running mean of lateral tail-tip position, m
TIP_VAR = 24                  # running variance of tail-tip position, m^2
TIPV_SQ = 25                  # running mean square of tail-tip lateral speed, m^2/s^2
TIP_VAR2, TIPV_SQ2 = 26, 27   # second low-pass stage of both (cuts the 2f ripple of f_hat, A_hat)
ENERGY = 28                   # integral of YDOT_LP^2 dt, m^2/s (energy proxy)
PATH = 29                     # path length over ground, m
STATE_DIM = 30
# The split at the joint (core.integrator): the CPG side never reads the body; the body side
# reads the CPG side only through the joint kinematics. The CPG node owns the first, the
# dynamics node the second.
CPG_SIDE_START, CPG_SIDE_END = CPG0, ENERGY + 1     # indices 6..28
BODY_SIDE = (X, Y, PSI, U, V, R, PATH)

# --- per-fish control inputs, held constant over a control period
IN_LAMBDA, IN_KAPPA, IN_MODE, IN_CMD1, IN_CMD2 = 0, 1, 2, 3, 4
INPUT_DIM = 5
MODE_CPG, MODE_DIRECT = 0.0, 1.0

# --- per-fish current parameters
# kind: 0 none, 1 constant, 2 two-pulse Gaussian gust, 3 sinusoidally varying speed
CUR_KIND, CUR_SPEED, CUR_DIR, CUR_A, CUR_B, CUR_C, CUR_D, CUR_E = range(8)
CURRENT_DIM = 8
CURRENT_NONE, CURRENT_CONSTANT, CURRENT_GUST, CURRENT_SINE = 0, 1, 2, 3
