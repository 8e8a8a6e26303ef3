"""Two processes exchange full-size camera images through the shared-memory Fast DDS profile.

The publisher is a child process (``test/helpers/image_pub.py``) started with
``ros_env.local_dds_env()``; the subscriber lives in this test process
(``test/helpers/dds_measure.py``, which also prints the latency table). Checked:
>= 95 % of 50 bgr8 1536x1024 images at 10 Hz arrive intact, the one-way latency is
reported, and the publisher's participant owns the 64 MiB SHM segment of
``config/fastdds_shm.xml`` and no UDP socket (so the rmw really used the profile).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from suture_perception import ros_env

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))
from dds_measure import measure  # noqa: E402

WIDTH, HEIGHT, COUNT, RATE = 1536, 1024, 50, 10.0
SEGMENT_BYTES = 64 * 1024 * 1024


def _udp_sockets(pid: int) -> int:
    """Number of UDP/UDPv6 sockets owned by process ``pid``."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            inodes.add(os.readlink(f"/proc/{pid}/fd/{fd}"))
        except OSError:  # fd closed meanwhile
            pass
    count = 0
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        if os.path.exists(table):
            for line in open(table).read().splitlines()[1:]:
                count += f"socket:[{line.split()[9]}]" in inodes
    return count


def _largest_fastdds_segment(pid: int) -> int:
    """Largest mapping of a ``/dev/shm/fastdds_*`` segment in process ``pid`` (bytes)."""
    best = 0
    for line in open(f"/proc/{pid}/maps"):
        if "/dev/shm/fastdds_" in line and "port" not in line.rsplit("/", 1)[-1]:
            lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
            best = max(best, hi - lo)
    return best


def test_full_size_images_between_processes():
    """Reliable depth 5 (the QoS chosen: it stays at 100 % on a loaded machine)."""
    seen: dict[str, int] = {}

    def inspect(pid: int) -> None:  # the publisher is up and matched
        seen["segment"], seen["udp"] = _largest_fastdds_segment(pid), _udp_sockets(pid)

    res = measure("reliable", count=COUNT, rate=RATE, width=WIDTH, height=HEIGHT, depth=5, on_running=inspect)
    assert res.returncode == 0, f"publisher failed: {res.stderr[-500:]}"
    assert res.sent == COUNT
    assert not res.corrupted, f"corrupted images: {res.corrupted}"
    assert res.received >= 0.95 * COUNT, f"only {res.received}/{COUNT} images arrived"
    assert seen.get("segment", 0) >= SEGMENT_BYTES, f"no 64 MiB SHM segment ({seen})"
    assert seen["udp"] == 0, f"publisher opened {seen['udp']} UDP sockets: the SHM-only profile was not used"
    print("\n" + res.row("reliable", RATE))


def test_local_dds_env_settings():
    base = {"ROS_LOCALHOST_ONLY": "1", "ROS_STATIC_PEERS": "10.0.0.7", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
            "FASTRTPS_DEFAULT_PROFILES_FILE": "/elsewhere.xml", "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
            "ROS_DOMAIN_ID": "42", "KEEP": "me"}
    env = ros_env.local_dds_env(base=base)
    assert not {"ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS", "FASTDDS_BUILTIN_TRANSPORTS",
                "FASTRTPS_DEFAULT_PROFILES_FILE"} & set(env)
    assert env["ROS_DOMAIN_ID"] == "42" and env["KEEP"] == "me"  # a parent's domain is handed down
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert Path(env["FASTDDS_DEFAULT_PROFILES_FILE"]).name == "fastdds_shm.xml"
    assert ros_env.local_dds_env(domain_id=7, base=base)["ROS_DOMAIN_ID"] == "7"
    fresh = ros_env.local_dds_env(base={})
    assert 1 <= int(fresh["ROS_DOMAIN_ID"]) <= 100


def test_profile_is_shm_only_with_64mib_segment():
    import xml.etree.ElementTree as ET

    ns = {"f": "http://www.eprosima.com"}
    root = ET.parse(ros_env.local_dds_env(base={})["FASTDDS_DEFAULT_PROFILES_FILE"]).getroot()
    transports = root.findall(".//f:transport_descriptor", ns)
    assert [t.findtext("f:type", namespaces=ns) for t in transports] == ["SHM"]
    assert int(transports[0].findtext("f:segment_size", namespaces=ns)) >= SEGMENT_BYTES
    participant = root.find(".//f:participant[@is_default_profile='true']", ns)
    assert participant.findtext("f:rtps/f:useBuiltinTransports", namespaces=ns) == "false"
    assert [t.text for t in participant.findall("f:rtps/f:userTransports/f:transport_id", ns)] == [
        transports[0].findtext("f:transport_id", namespaces=ns)]
