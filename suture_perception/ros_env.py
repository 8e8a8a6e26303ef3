"""DDS hygiene: keep every rclpy process of tests, demo and scripts on this machine.

``local_dds_env()`` returns environment variables that restrict discovery to localhost,
pick a ROS domain id unique to the calling process tree and select the package's
shared-memory-only Fast DDS profile (``config/fastdds_shm.xml``). ``apply()`` writes them
into ``os.environ``; call it before ``import rclpy`` initialises anything, and pass the
same mapping to child processes (``subprocess.Popen(env=...)``) so they share the domain.
"""
from __future__ import annotations

import os
from typing import Mapping

from .params import config_path

PROFILE_FILE = "fastdds_shm.xml"


def unique_domain_id(seed: int | None = None) -> int:
    """A domain id in [1, 100] derived from ``seed`` (default: this process id).

    Domain ids above 101 collide with the ephemeral port range on Linux for Fast DDS
    unicast ports, so the range is kept small; the pid makes parallel runs distinct.
    """
    seed = os.getpid() if seed is None else seed
    return 1 + (seed % 100)


def local_dds_env(domain_id: int | None = None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Copy of ``base`` (default ``os.environ``) with localhost-only DDS settings.

    An already set ``ROS_DOMAIN_ID`` is kept unless ``domain_id`` is given, so that a
    parent (a test, the demo) can hand its domain down to the processes it starts.
    """
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    else:
        env.setdefault("ROS_DOMAIN_ID", str(unique_domain_id()))
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    profile = str(config_path(PROFILE_FILE))
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = profile
    env["RMW_FASTRTPS_USE_QOS_FROM_XML"] = env.get("RMW_FASTRTPS_USE_QOS_FROM_XML", "0")
    return env


def apply(domain_id: int | None = None) -> dict[str, str]:
    """Put ``local_dds_env()`` into ``os.environ`` and return it."""
    env = local_dds_env(domain_id)
    os.environ.update(env)
    return env
