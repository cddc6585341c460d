"""The trajectories ``test_actuator.py`` holds the model to with the envelope off: written by
``trajectories`` run on the model *before* the actuator (commit ad70357), into
``test/fixtures/model_before_actuator.npz``::

    git archive ad70357 robofish_ros config | tar -x -C /tmp/before
    PYTHONPATH=/tmp/before python test/actuator_reference.py test/fixtures/model_before_actuator.npz

and, with ``--envelope E``, the same schedule through the servo model ``fish.joint_actuator.envelope`` E
of commit e21c05a (before the simulator's speed-ups, each to the same bits), into
``test/fixtures/model_envelope_E.npz``, which ``test_actuator.py`` holds today's model to::

    git archive e21c05a robofish_ros config | tar -x -C /tmp/e21c05a
    PYTHONPATH=/tmp/e21c05a python test/actuator_reference.py test/fixtures/model_envelope_2.npz --envelope 2
"""

import math
import sys

import numpy as np

PERIODS, SUB_STEPS = 40, 10  # 400 RK4 steps of 0.01 s


def inputs_schedule(model, layout):
    """Per control period: one CPG fish (lambda through hard turns past the joint knee, kappa 0.6-1.4)
    and one direct-drive fish (3 Hz, +-35 deg commands, clipped at the servo's +-30 deg)."""
    out = []
    for k in range(PERIODS):
        t = k * SUB_STEPS * 0.01
        lam = 6.0 * math.sin(2 * math.pi * 0.4 * t)
        kappa = 1.0 + 0.4 * math.sin(2 * math.pi * 0.3 * t + 0.5)
        cmd1 = math.radians(35.0) * math.sin(2 * math.pi * 3.0 * t)
        cmd2 = math.radians(35.0) * math.sin(2 * math.pi * 3.0 * t - 1.0)
        inp = np.concatenate([model.inputs(1, lam=lam, kappa=kappa),
                              model.inputs(1, mode=layout.MODE_DIRECT, cmd1=cmd1, cmd2=cmd2)])
        out.append(inp)
    return np.array(out)


def trajectories(model, layout, currents):
    """(inputs (PERIODS, 2, INPUT_DIM), states (PERIODS + 1, 2, STATE_DIM)) through the batched integrator."""
    S = model.initial_state(2)
    T = np.zeros(2)
    cp = np.stack([currents.make("gust", 0.3, 2.0, amplitude=1.0, shift=-7.0)] * 2)
    INP = inputs_schedule(model, layout)
    states = [S.copy()]
    for k in range(PERIODS):
        model.advance(S, T, INP[k], cp, SUB_STEPS)
        states.append(S.copy())
    return INP, np.array(states)


if __name__ == "__main__":
    from robofish_ros.core import currents
    from robofish_ros.core import layout
    from robofish_ros.core.sim import FishModel

    from robofish_ros.core import config

    cfg = config.default()
    if "--envelope" in sys.argv:
        cfg = cfg.override("fish.joint_actuator.envelope", int(sys.argv[sys.argv.index("--envelope") + 1]))
    inp, states = trajectories(FishModel.from_config(cfg), layout, currents)
    np.savez(sys.argv[1], inputs=inp, states=states)
