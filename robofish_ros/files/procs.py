"""Child processes: an environment set for a block, and a child that ends with its parent.

Here, the lowest layer, because the supervisor of the node graph (apps), the benchmarks' process
pools (apps) and training's background validation (learning) all start children with them.
"""

from __future__ import annotations

import contextlib
import os
import signal


@contextlib.contextmanager
def environ_set(values: dict):
    """``os.environ`` with ``values`` set for the block, then as it was (unset names unset again)."""
    saved = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def die_with_parent(sig: int = signal.SIGTERM, parent: int | None = None) -> None:
    """In a child (before exec, or as a process pool's initializer; Linux): signal ``sig`` when the thread
    that started it ends (with its process, whatever killed it), so that no child runs on alone. With
    ``parent`` (its pid, known to the caller): a parent already gone before this ran ends the child too."""
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig))
    except (OSError, AttributeError):  # not Linux: the parent's own shutdown still stops its children
        pass
    if parent is not None and os.getppid() != parent:
        os.kill(os.getpid(), sig)
