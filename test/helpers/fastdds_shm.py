"""Fast DDS shared-memory files in /dev/shm: find and remove the ones nobody uses any more.

Every participant with the SHM transport creates a segment (``fastdds_<hex>`` plus its lock
file ``fastdds_<hex>_el``) and port queues (``fastdds_port<N>``, ``_el``, and the semaphore
``sem.fastdds_port<N>_mutex``). A process that exits cleanly removes its segment; one that is
killed leaves it behind (64 MiB each with the package's profile). ``remove_zombies(created)``
deletes, among the names in ``created``, those that no process maps and whose lock file
nobody holds; files younger than ``MIN_AGE_S`` are left alone (a participant may be creating
them right now), as is everything of other users' or other test sessions' live processes.
"""
from __future__ import annotations

import errno
import fcntl
import os
import time
from pathlib import Path

SHM = Path("/dev/shm")
PREFIXES = ("fastdds_", "fastrtps_", "sem.fastdds_", "sem.fastrtps_")
MIN_AGE_S = 2.0


def entries() -> set[str]:
    """Names of the Fast DDS files in /dev/shm now."""
    try:
        return {p.name for p in SHM.iterdir() if p.name.startswith(PREFIXES)}
    except OSError:
        return set()


def _mapped() -> set[str]:
    """/dev/shm names mapped by any process this user can inspect."""
    names = set()
    for maps in Path("/proc").glob("[0-9]*/maps"):
        try:
            text = maps.read_text()
        except OSError:  # exited, or not ours
            continue
        for line in text.splitlines():
            path = line.rsplit(" ", 1)[-1]
            if path.startswith("/dev/shm/"):
                names.add(path[len("/dev/shm/"):].removesuffix(" (deleted)"))
    return names


def _lock_free(name: str) -> bool:
    """Nobody holds the exclusive lock of ``name`` (its ``_el`` file), or it has none."""
    lock = SHM / f"{name}_el"
    try:
        fd = os.open(lock, os.O_RDONLY)
    except FileNotFoundError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
            return False
        raise
    finally:
        os.close(fd)  # releases the lock if it was taken
    return True


def _base(name: str) -> str:
    """The segment or port a file belongs to: ``fastdds_port7000`` for all four of its files."""
    if name.startswith("sem."):
        name = name[len("sem."):].removesuffix("_mutex")
    return name.removesuffix("_el")


def zombies(created: set[str]) -> list[str]:
    """The files in ``created`` that belong to a segment or port nobody uses any more."""
    mapped, now = _mapped(), time.time()
    groups: dict[str, list[str]] = {}
    for name in created & entries():
        groups.setdefault(_base(name), []).append(name)
    dead = []
    for base, names in groups.items():
        try:
            young = any(now - (SHM / n).stat().st_ctime < MIN_AGE_S for n in names)
        except FileNotFoundError:
            continue
        if not young and base not in mapped and _lock_free(base):
            dead += names
    return sorted(dead)


def remove_zombies(created: set[str]) -> list[str]:
    """Delete ``zombies(created)``; the names removed."""
    removed = []
    for name in zombies(created):
        try:
            (SHM / name).unlink()
            removed.append(name)
        except FileNotFoundError:
            pass
    return removed
