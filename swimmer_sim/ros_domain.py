"""ROS domain ids for concurrent runs on one machine, leased through lock files (no ROS import).

Two test runs (or benchmarks) in the same ROS domain see each other's nodes: a recorder records
the other run's topics, a command reaches the other run's sim_node. Deriving the id from the
process id collides as soon as two pids agree modulo the range, so each run leases one instead:
:func:`allocate_domain_id` takes an exclusive, non-blocking ``flock`` on ``<lock dir>/<id>.lock``
for the first free id and keeps the file open for the life of the process. The kernel drops
the lock when the process ends, however it ends (SIGKILL included), so a crashed run never
leaves a domain taken.

Ids are 1..101: with the default port mapping (port base 7400, domain gain 250, participant
gain 2) a Linux host can use domains 0..101 before the ports of a domain reach the ephemeral
range, and 0 is the default domain of every ROS node that sets nothing, a user's robot
included, so it is never leased. A run that leases an id is isolated only from other runs
that lease through the same lock directory; the leases are per user.

Only processes that lease coordinate: nodes started by hand with ``ROS_DOMAIN_ID`` set are not
seen, which is why tests always lease instead of trusting an exported ``ROS_DOMAIN_ID`` (one
exported for the user's own robot would make the tests join it).
"""

from __future__ import annotations

import errno
import fcntl
import os
import random
import tempfile
from pathlib import Path

__all__ = ["DOMAIN_IDS", "DomainLease", "DomainsExhaustedError", "allocate_domain_id",
           "default_lock_dir"]

#: The ids that are leased, in scan order from a random start: 1..101 (see the module notes).
DOMAIN_IDS = range(1, 102)


class DomainsExhaustedError(RuntimeError):
    """Every domain id of the range is leased by a running process."""


class DomainLease:
    """An exclusive hold on one ROS domain id, kept while this object's lock file is open.

    Parameters
    ----------
    domain_id : int
        The leased id.
    path : Path
        The lock file (``<lock dir>/<id>.lock``); it holds the pid of the lease holder, for
        people looking at the directory.
    fd : int
        The open, flock-ed file descriptor. Not inherited by child processes.

    Notes
    -----
    The lease ends with :meth:`release`, at the end of a ``with`` block, or when the process
    exits. Child processes do not hold it: a node left running after its test run ended is
    not protected against the next run that leases the same id.
    """

    def __init__(self, domain_id: int, path: Path, fd: int):
        self.domain_id = domain_id
        self.path = path
        self._fd: int | None = fd

    @property
    def held(self) -> bool:
        """True until :meth:`release`."""
        return self._fd is not None

    def release(self) -> None:
        """Give the id back (safe to call more than once)."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)        # closing the only descriptor drops the flock

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc) -> bool:
        self.release()
        return False

    def __repr__(self) -> str:
        state = "held" if self.held else "released"
        return f"<DomainLease {self.domain_id} {state} {self.path}>"


def default_lock_dir() -> Path:
    """``$XDG_RUNTIME_DIR/swimmer_sim-ros-domains``, else ``<tmp>/swimmer_sim-ros-domains-<uid>``.

    The runtime directory is private to the user and emptied at logout; the fallback in the
    shared temporary directory carries the uid so that users do not share (or block) leases.
    """
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime and Path(runtime).is_dir():
        return Path(runtime) / "swimmer_sim-ros-domains"
    return Path(tempfile.gettempdir()) / f"swimmer_sim-ros-domains-{os.getuid()}"


def _lock_dir(lock_dir) -> Path:
    path = Path(default_lock_dir() if lock_dir is None else lock_dir)
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    if path.stat().st_uid != os.getuid():
        # another user's directory in /tmp: its locks are not ours to trust or to take
        raise PermissionError(f"lock directory {path} belongs to another user")
    return path


def allocate_domain_id(lock_dir=None, ids=DOMAIN_IDS, *, seed=None) -> DomainLease:
    """Lease the first free ROS domain id of ``ids``, scanning from a pseudo-random start.

    Parameters
    ----------
    lock_dir : path-like, optional
        Directory of the lock files (created, mode 0700); default :func:`default_lock_dir`.
    ids : sequence of int
        Candidate ids, default :data:`DOMAIN_IDS` (1..101).
    seed : optional
        Seed of the scan's start (tests); default: random. Runs started together then start
        their scans at different ids, so they rarely contend for the same lock.

    Returns
    -------
    DomainLease
        Held until released or until the process exits.

    Raises
    ------
    DomainsExhaustedError
        When every id is leased by a live process.
    PermissionError
        When the lock directory belongs to another user.
    """
    ids = list(ids)
    if not ids:
        raise ValueError("no domain ids to lease from")
    directory = _lock_dir(lock_dir)
    start = random.Random(seed).randrange(len(ids))
    for domain_id in ids[start:] + ids[:start]:
        path = directory / f"{domain_id}.lock"
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                continue
            raise
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        return DomainLease(domain_id, path, fd)
    raise DomainsExhaustedError(
        f"all {len(ids)} ROS domain ids {ids[0]}..{ids[-1]} are leased by running processes "
        f"(lock files in {directory}); wait for other test runs to finish")
