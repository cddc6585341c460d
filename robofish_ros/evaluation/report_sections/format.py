"""Number formatting and Markdown helpers every section of REPORT.md shares, and the bars it judges by."""

from __future__ import annotations

import math
from ...core import config as _config


SECTORS = ("front", "near_rear_right", "near_rear_left", "deep_rear_right", "deep_rear_left")


SECTORS = ("front", "near_rear_right", "near_rear_left", "deep_rear_right", "deep_rear_left")
# the bars the report judges by: config/protocols.yaml's ``bars`` (the shipped policies' tests read the same)
_BARS = _config.default()


_BARS = _config.default()
SOLVED = _BARS.num("protocols.bars.solved")  # "reaches every target": success rate at or above this



# ------------------------------------------------------------------ formatting
def _fin(x) -> bool:
    return x is not None and not (isinstance(x, float) and not math.isfinite(x))



def _f(x, d=3):
    return f"{x:.{d}f}" if _fin(x) else "–"



def _ms(m, s, d=3):
    return f"{_f(m, d)} ± {_f(s, d)}"



def _pct(x, d=1):
    return _f(100 * x, d) if _fin(x) else "–"



def _ci(ci, d=2):
    return f"[{_f(100 * ci[0], d)}, {_f(100 * ci[1], d)}]"



def _pci(ci, d=2):
    """A paper interval, already in percent."""
    return f"[{ci[0]:.{d}f}, {ci[1]:.{d}f}]"



def _minus(s: str) -> str:
    return s.replace("-", "−")



def _table(head, rows):
    out = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)



def _capital(s: str) -> str:
    return s[:1].upper() + s[1:]



def _count(n: int, word: str) -> str:
    return {1: "one", 2: "two", 3: "three"}.get(n, str(n)) + " " + word + ("" if n == 1 else "s")



def _percent(v) -> str:
    return f"{100 * v:.1f} %"



def _seconds(v) -> str:
    return f"{v:.2f} s"



def _three(v) -> str:
    return f"{v:.3f}"



def _g(v):
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)
