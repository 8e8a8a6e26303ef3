"""DDS hygiene: keep every rclpy process of tests, demo and scripts on this machine.

``local_dds_env()`` returns environment variables that pick a ROS domain id unique to the
calling process tree and select the package's shared-memory-only Fast DDS profile
(``config/fastdds_shm.xml``). ``apply()`` writes them into ``os.environ``; call it before
``rclpy.init()``, and pass the same mapping to child processes (``subprocess.Popen(env=...)``)
so they share the domain.

Why the discovery range is ``SYSTEM_DEFAULT`` and not ``LOCALHOST``: rmw_fastrtps_cpp turns
``LOCALHOST`` into UDP locators (a 127.0.0.1 initial peer and a UDP metatraffic locator);
with the SHM-only profile no transport can serve them and Fast DDS falls back to its
builtin UDPv4 + small-SHM transports, opening UDP sockets on every interface. With
``SYSTEM_DEFAULT`` the rmw leaves the profile alone: the participant owns a single SHM
transport (64 MiB segment), so discovery and data can only reach processes on this host.
"""
from __future__ import annotations

import os
from typing import Mapping

from .params import config_path

PROFILE_FILE = "fastdds_shm.xml"
# would add network transports, peers or another XML profile behind the profile's back
_REMOVED = ("ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER",
            "FASTDDS_BUILTIN_TRANSPORTS", "FASTRTPS_DEFAULT_PROFILES_FILE")


def unique_domain_id(seed: int | None = None) -> int:
    """A domain id in [1, 100] derived from ``seed`` (default: this process id).

    Domain ids above 101 collide with the ephemeral port range on Linux for Fast DDS
    unicast ports, so the range is kept small; the pid makes parallel runs distinct.
    """
    seed = os.getpid() if seed is None else seed
    return 1 + (seed % 100)


def local_dds_env(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Copy of ``base`` (default ``os.environ``) with this-host-only DDS settings.

    Variables that would re-enable network transports or peers (``_REMOVED``) are dropped.
    An already set ``ROS_DOMAIN_ID`` is kept unless ``domain_id`` is given, so that a
    parent (a test, the demo) can hand its domain down to the processes it starts.
    """
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    else:
        env.setdefault("ROS_DOMAIN_ID", str(unique_domain_id()))
    for key in _REMOVED:
        env.pop(key, None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    env["RMW_IMPLEMENTATION"] = "rmw_fastrtps_cpp"  # the profile is Fast DDS XML
    profile = str(config_path(PROFILE_FILE))
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    env["RMW_FASTRTPS_USE_QOS_FROM_XML"] = env.get("RMW_FASTRTPS_USE_QOS_FROM_XML", "0")
    return env


def apply(domain_id: int | None = None) -> dict[str, str]:
    """Put ``local_dds_env()`` into ``os.environ`` and return it."""
    env = local_dds_env(domain_id)
    for key in _REMOVED:
        os.environ.pop(key, None)
    os.environ.update(env)
    return env
