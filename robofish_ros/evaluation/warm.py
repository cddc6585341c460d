"""Compile (or load from numba's cache) the batched kernels that evaluation and training call.

:func:`robofish_ros.control.warm.graph_kernels` does this for the node graph's one-fish kernels; these
are the batched ones (the tasks' steps with and without obstacles, currents, the joint meter, CPG and
direct drive). ``scripts/test.sh`` runs both at once before the suite on a cold cache (a fresh clone),
one process each on the two cores, so the tests that first need them do not compile them in their own
time, and the two test workers never compile the same kernels side by side.
"""

from __future__ import annotations

from ..control import load_policy
from ..control.loading import default_policy_spec
from ..core import config as config_files
from ..core.protocols import PROTOCOLS
from . import runner
from .evaluate import episodes_of


def batch_kernels(cfg=None) -> None:
    """Two episodes of every protocol with its task's shipped policy (and the target task's no-CPG one,
    direct drive), with the joint meter and without (what validation runs)."""
    cfg = cfg if cfg is not None else config_files.default()
    for name in PROTOCOLS:
        pr = episodes_of(name, 0, cfg, 2)
        specs = [default_policy_spec(pr.task)] + ([default_policy_spec(pr.task, direct=True)] if pr.task == "target" else [])
        for spec in specs:
            policy = load_policy(spec, task=pr.task, cfg=cfg)
            for measure in (True, False):
                runner.run(policy, pr, cfg, measure_joints=measure)
