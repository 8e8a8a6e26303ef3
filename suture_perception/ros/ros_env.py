# Copyright 2026 suture_perception maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""DDS hygiene: keep every rclpy process of tests, demo and scripts on this machine.

``local_dds_env()`` returns environment variables for rmw_fastrtps_cpp: a ROS domain id
unique to the calling process tree, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (the
developer guide's rule) and the package's Fast DDS profile ``config/fastdds_shm.xml``.
``apply()`` writes them into ``os.environ``; call it before ``rclpy.init()``, and pass the
same mapping to child processes (``subprocess.Popen(env=...)``) so they share the domain.

What each piece does with rmw_fastrtps_cpp 9.3.3 / Fast DDS 3.2:

* ``LOCALHOST`` makes the rmw drop the multicast discovery locators, add a UDPv4
  metatraffic unicast locator and 127.0.0.1 initial peers, so discovery only reaches
  processes of this host.
* The profile turns Fast DDS's builtin transports off and declares two transports, in
  this order: shared memory with a 64 MiB segment (a 1536x1024 bgr8 image is 4.7 MB),
  which carries user data to readers on this host, and UDPv4 allowed only on 127.0.0.1,
  which serves the rmw's UDPv4 locators, so every listening socket is bound to loopback.

Known limit: under ``LOCALHOST`` this rmw version also appends its own default SHM
(512 KiB) and unrestricted UDPv4 transports after the profile's, whatever the XML says.
Their receive ports are already taken by the loopback transport, and locator selection
prefers the first SHM transport, so neither carries our data, but the extra UDPv4
transport still opens two send-only sockets: one on 0.0.0.0 and one on each non-loopback
interface address (kernel-chosen ports; Fast DDS never reads them). test_dds.py measures
all of this. ``SYSTEM_DEFAULT`` would avoid those two sockets but breaks the guide's rule.
"""
from __future__ import annotations

import fcntl
import os
import socket
import time
from pathlib import Path
from typing import Mapping

from ..params import config_path

PROFILE_FILE = "fastdds_shm.xml"
# would add network transports, peers or another XML profile behind the profile's back
_REMOVED = ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER",
            "FASTDDS_BUILTIN_TRANSPORTS", "FASTRTPS_DEFAULT_PROFILES_FILE")


# RTPS well-known ports: domain d owns [PORT_BASE + DOMAIN_GAIN * d, ... + DOMAIN_GAIN)
PORT_BASE, DOMAIN_GAIN = 7400, 250
_reserved: dict[int, socket.socket] = {}  # domain -> socket held for this process's lifetime


def _bound_udp_ports() -> set[int]:
    """Local ports of every UDP socket on this host (/proc/net/udp, udp6)."""
    ports = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = open(table).read().splitlines()[1:]
        except OSError:
            continue
        ports.update(int(line.split()[1].rsplit(":", 1)[1], 16) for line in lines)
    return ports


def _domain_in_use(domain: int, bound: set[int]) -> bool:
    low = PORT_BASE + DOMAIN_GAIN * domain
    return any(low <= port < low + DOMAIN_GAIN for port in bound)


def unique_domain_id(seed: int | None = None) -> int:
    """A domain id in [1, 100] that no process on this host uses, tried from ``seed`` on
    (default: this process id); ``1 + seed % 100`` if all are taken.

    Domain ids above 101 collide with the ephemeral port range on Linux for Fast DDS
    unicast ports, so the range is kept small. A domain is in use when a UDP socket is bound
    to one of its RTPS ports: a participant, or the reservation ``apply()`` holds so that
    parallel runs (other test sessions, a demo) never share a domain, even between two tests.
    """
    seed = os.getpid() if seed is None else seed
    bound = _bound_udp_ports()
    for k in range(100):
        domain = 1 + (seed + k) % 100
        if domain in _reserved or not _domain_in_use(domain, bound):
            return domain
    return 1 + (seed % 100)


def _reserve(domain: int) -> None:
    """Bind the domain's last RTPS port (participant 119's, never used) on loopback for the
    rest of this process: ``unique_domain_id`` elsewhere then sees the domain taken."""
    if domain in _reserved or not 0 < domain <= 101:
        return
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", PORT_BASE + DOMAIN_GAIN * domain + DOMAIN_GAIN - 1))
    except OSError:  # held already (a parent of this process tree) or taken
        sock.close()
        return
    _reserved[domain] = sock


def local_dds_env(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Copy of ``base`` (default ``os.environ``) with this-host-only DDS settings.

    Variables that would re-enable network transports or peers (``_REMOVED``) are dropped.
    An already set ``ROS_DOMAIN_ID`` is kept unless ``domain_id`` is given, so that a
    parent (a test, the demo) can hand its domain down to the processes it starts.
    """
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    elif "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(unique_domain_id())
    for key in _REMOVED:
        env.pop(key, None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"  # the profile is Fast DDS XML
    profile = str(config_path(PROFILE_FILE))
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    env["RMW_FASTRTPS_USE_QOS_FROM_XML"] = env.get("RMW_FASTRTPS_USE_QOS_FROM_XML", "0")
    return env


def apply(domain_id: int | None = None) -> dict[str, str]:
    """Put ``local_dds_env()`` into ``os.environ`` and return it; the domain stays reserved
    (``_reserve``) while this process lives."""
    env = local_dds_env(domain_id)
    for key in _REMOVED:
        os.environ.pop(key, None)
    os.environ.update(env)
    if domain_id is None:
        try:
            _reserve(int(env["ROS_DOMAIN_ID"]))
        except ValueError:  # not an integer: rclpy reports it
            pass
    return env


SHM_DIR = Path("/dev/shm")
_SHM_PREFIXES = ("fastdds_", "fastrtps_")


def _shm_in_use(shm_dir: Path) -> set[str]:
    """Names of the files in ``shm_dir`` that a readable process maps or holds open (``/proc``)."""
    used, prefix = set(), str(shm_dir) + "/"
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            for line in (entry / "maps").read_text().splitlines():
                path = line.split(None, 5)[-1] if line.count(" ") >= 5 else ""
                if path.startswith(prefix):
                    used.add(path[len(prefix):].split(" ")[0])
            for fd in (entry / "fd").iterdir():
                target = os.readlink(fd)
                if target.startswith(prefix):
                    used.add(target[len(prefix):].split(" ")[0])
        except (FileNotFoundError, PermissionError):  # ended meanwhile, or not ours to read
            continue
    return used


def _unlocked(path: Path) -> bool:
    """True if nobody holds a lock on ``path``: Fast DDS keeps one on a segment's or port's ``_el``
    file for as long as its process lives."""
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def stale_shm_segments(shm_dir: Path = SHM_DIR, min_age_s: float = 2.0) -> list[Path]:
    """Fast DDS shared-memory files (``fastdds_*``/``fastrtps_*`` segments and ports with their ``_el``
    lock files and ``sem.*_mutex`` semaphores) of this user whose lock file nobody holds and that no
    readable process maps or holds open, older than ``min_age_s``: what a killed or crashed process
    left behind (a segment is the profile's 64 MiB). A family goes as a whole or not at all."""
    try:
        names = {p.name: p for p in shm_dir.iterdir()}
    except OSError:
        return []
    used, now, uid, stale = _shm_in_use(shm_dir), time.time(), os.getuid(), []
    for name, path in names.items():
        if not name.startswith(_SHM_PREFIXES) or name.endswith("_el") or f"{name}_el" not in names:
            continue
        family = [names[n] for n in (name, f"{name}_el", f"sem.{name}_mutex") if n in names]
        try:
            if any(p.stat().st_uid != uid for p in family) or now - path.stat().st_mtime < min_age_s:
                continue
        except FileNotFoundError:
            continue
        if not any(p.name in used for p in family) and _unlocked(names[f"{name}_el"]):
            stale.extend(family)
    return stale


def remove_stale_shm(shm_dir: Path = SHM_DIR, min_age_s: float = 2.0) -> int:
    """Remove ``stale_shm_segments``; returns the bytes freed."""
    freed = 0
    for path in stale_shm_segments(shm_dir, min_age_s):
        try:
            size = path.stat().st_size
            path.unlink()
            freed += size
        except FileNotFoundError:
            pass
    return freed
