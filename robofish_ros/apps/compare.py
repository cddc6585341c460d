"""``robofish compare``: paired McNemar and bootstrap comparison of policies against the first (Table 4)."""

from __future__ import annotations

import math

from ..evaluation.compare import compare
from .output import emit, json_safe


def _f(v, spec):
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def command(a) -> int:
    r = compare(a.protocol, a.policies, a.seed, progress=not a.no_progress)
    lines = [f"compare on {a.protocol} (seed {a.seed}), reference {a.policies[0]}"]
    for s in r["summaries"]:
        lines.append(f"  {s['policy']:<26} {s['successes']:>3}/{s['episodes']}  arrival {_f(s['arrival_time_mean_s'], '.2f')} s")
    for c in r["comparisons"]:
        lines.append(f"  vs {c['policy']}: success diff {100 * c['success_rate_difference']:+.1f} %  discordant "
                     f"{c['a_only']}/{c['b_only']}  McNemar p {_f(c['mcnemar_p'], '.3g')} (exact {_f(c['mcnemar_exact_p'], '.3g')})")
        for m in c["metrics"].values():
            lo, hi = m["bootstrap_ci"]
            lines.append(f"      {m['label']:<22} {_f(m['mean_difference'], '+.3f')}  [{_f(lo, '+.3f')}, {_f(hi, '+.3f')}]")
    emit(json_safe(r), a.json, lines)
    return 0
