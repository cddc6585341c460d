"""Paired comparison of policies on one protocol (Table 4): every policy plays the same episodes.

Against the first policy A, for each other policy B: the discordant pairs, McNemar's test
(chi^2 with continuity correction, as the paper, and exact), the success-rate difference, and
for arrival time, path stretch, path length and energy proxy the mean of (A - B) over the
episodes both solved, with a seeded paired bootstrap 95 % CI. Negative = A faster / shorter.
"""

from __future__ import annotations

import numpy as np

from ..control import load_policy
from ..core import config as _config
from ..core import protocols
from . import runner, stats

PAIRED_METRICS = (("arrival_time_s", "Arrival time (s)"), ("path_stretch", "Path stretch"),
                  ("path_length_m", "Path length (m)"), ("energy_proxy_m2ps", "Energy proxy (m^2/s)"))


def paired(a: runner.EvalResult, b: runner.EvalResult, resamples: int = 10_000, seed: int = 0) -> dict:
    if len(a.episodes) != len(b.episodes) or a.protocol.name != b.protocol.name or a.protocol.seed != b.protocol.seed:
        raise ValueError("paired comparison needs both policies on the same protocol, seed and episodes")
    sa = np.array([e["success"] for e in a.episodes])
    sb = np.array([e["success"] for e in b.episodes])
    n_b, n_c = stats.discordant(sa, sb)
    both = sa & sb
    out = {"policy": b.policy, "against": a.policy, "episodes": len(sa), "both_solved": int(both.sum()),
           "a_only": n_b, "b_only": n_c, "success_rate_difference": float(sa.mean() - sb.mean()),
           # paired bootstrap over episodes of the success indicators
           "success_rate_difference_ci": list(stats.paired_bootstrap(sa.astype(float), sb.astype(float), resamples,
                                                                    seed)[1:]),
           "mcnemar_p": stats.mcnemar(n_b, n_c), "mcnemar_exact_p": stats.mcnemar(n_b, n_c, exact=True),
           "metrics": {}}
    for key, label in PAIRED_METRICS:
        x = np.array([e[key] for e in a.episodes], float)[both]
        y = np.array([e[key] for e in b.episodes], float)[both]
        m, lo, hi = stats.paired_bootstrap(x, y, resamples, seed)
        out["metrics"][key] = {"label": label, "mean_difference": m, "bootstrap_ci": [lo, hi]}
    return out


def compare(protocol: str, specs: list[str], seed: int = 0, cfg: _config.Config | None = None,
            progress: bool = False) -> dict:
    if len(specs) < 2:
        raise ValueError("compare needs at least two policies (the first is the reference)")
    cfg = cfg if cfg is not None else _config.default()
    pr = protocols.build(protocol, seed, cfg)
    pols = [load_policy(spec, task=pr.task, cfg=cfg) for spec in specs]  # every policy checked before any runs
    res = []
    for spec, pol in zip(specs, pols):
        r = runner.run(pol, pr, cfg, progress=progress)
        r.policy = spec
        res.append(r)
    n = int(cfg.num("protocols.metrics.bootstrap_resamples"))
    return {"protocol": protocol, "seed": seed, "reference": specs[0],
            "summaries": [runner.summarize(r, cfg) for r in res],
            "comparisons": [paired(res[0], r, n, seed) for r in res[1:]]}
