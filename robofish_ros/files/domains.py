"""ROS domain IDs claimed on this machine, so that two node graphs started here never share one.

Two graphs on one ROS domain with localhost discovery hear each other: a recorder of one records
the other's ``fish/state`` between its own, and the bag it writes measures nothing (seen when two
test suites ran side by side: bag-eval found three episode starts for two episodes). A random
domain alone makes that a 1-in-100 chance per pair of graphs, often enough across a test suite.

:func:`claim_domain` takes a domain that no other process of this machine holds: it holds
``flock`` on ``<tmp>/robofish_ros-domains/N.lock`` for as long as the claim lives (the kernel
drops it when the process dies, even by ``kill -9``, so a crash never leaves a stale claim). Only
robofish_ros's own tools claim; a graph that another program runs on a domain it chose is caught
by the episode manager instead (it refuses a graph in which its node names appear twice).

Layer: files (no ROS import): the supervisor claims before any node starts.
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
from pathlib import Path

# 0 is every ROS 2 tool's default (a graph started by hand without a domain lands there); 1..101 are
# the IDs whose DDS ports stay below Linux's ephemeral range (ROS 2's domain ID documentation)
DOMAINS = range(1, 102)
LOCK_FOLDER = "robofish_ros-domains"


class DomainClaim:
    """One claimed domain; ``release()`` (or the end of the process) gives it back."""

    def __init__(self, domain: int, fd: int | None):
        self.domain = domain
        self._fd = fd

    @property
    def held(self) -> bool:
        return self._fd is not None

    def fds(self) -> tuple[int, ...]:
        """The lock's descriptor, for ``subprocess``'s ``pass_fds``: children that inherit it hold the
        claim with this process (flock belongs to the open file), until the last of them exits."""
        return () if self._fd is None else (self._fd,)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the only descriptor drops the flock
            self._fd = None

    def __enter__(self) -> "DomainClaim":
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def __del__(self, close=os.close):  # os may be gone at interpreter shutdown: bound here
        if self._fd is not None:
            close(self._fd)
            self._fd = None


def lock_folder() -> Path:
    return Path(tempfile.gettempdir()) / LOCK_FOLDER


def _open(path: Path) -> int | None:
    """A descriptor of the lock file, made if missing (readable by every user: flock needs no write
    access, so another user's file locks as well as one's own); None if it cannot be opened."""
    try:
        return os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        pass
    except OSError:
        return None
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CREAT | os.O_EXCL, 0o644)
        os.fchmod(fd, 0o644)  # whatever the umask
        return fd
    except FileExistsError:  # made by another process a moment ago
        return _open(path)
    except OSError:
        return None


def _lock(path: Path) -> int | None:
    fd = _open(path)
    if fd is None:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # held (EWOULDBLOCK), or a file system without flock: not ours either way
        os.close(fd)
        return None
    return fd


def claim_domain(candidates=DOMAINS, rng: random.Random | None = None) -> DomainClaim:
    """A domain of ``candidates`` that no other process here holds, in random order (two machines'
    graphs never meet: discovery is localhost). When the lock folder cannot be made (a read-only
    /tmp) or every candidate is held, a random candidate, not held (``held`` is False: say so).
    Processes that share the temp folder (``TMPDIR``) see each other's claims."""
    rng = rng or random.SystemRandom()
    order = list(candidates)
    if not order:
        raise ValueError("claim_domain: no candidate domains")
    rng.shuffle(order)
    folder = lock_folder()
    try:
        folder.mkdir(exist_ok=True)
        if folder.stat().st_uid == os.getuid():
            folder.chmod(0o1777)  # every user of the machine claims in the same folder (sticky, as /tmp)
    except OSError:
        return DomainClaim(order[0], None)
    for domain in order:
        fd = _lock(folder / f"{domain}.lock")
        if fd is not None:
            return DomainClaim(domain, fd)
    return DomainClaim(order[0], None)
