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

"""Two processes exchange full-size camera images through the package's Fast DDS profile.

The publisher is a child process (``test/helpers/image_pub.py``) started with
``ros_env.local_dds_env()``; the subscriber lives in this test process
(``test/helpers/dds_measure.py``, which also prints the latency table). Checked, with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: all 50 bgr8 1536x1024 images (at most 10 Hz, each acknowledged
before the next) arrive intact; the publisher maps the 64 MiB SHM segment of ``config/fastdds_shm.xml`` and
the image bytes are found in it (user data went over SHM, not UDP); every UDP socket it
listens on is bound to loopback. The rmw_fastrtps_cpp 9.3.3 limit (two send-only sockets
off loopback, see ``ros_env``) is pinned by a strict xfail test.
"""
from __future__ import annotations

import ipaddress
import os
import sys
from pathlib import Path
from typing import Callable

import pytest

from suture_perception.ros import ros_env

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))
from dds_measure import measure  # noqa: E402

WIDTH, HEIGHT, COUNT, RATE = 1536, 1024, 50, 10.0
SEGMENT_BYTES = 64 * 1024 * 1024
PATTERN = bytes(range(256)) * 64  # 16 KiB of image_pub.py's pixel pattern


def _udp_sockets(pid: int) -> list[tuple[str, int]]:
    """(bound address, port) of every UDP/UDPv6 socket owned by process ``pid``."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            inodes.add(os.readlink(f"/proc/{pid}/fd/{fd}"))
        except OSError:  # fd closed meanwhile
            pass
    found = []
    for table in ("udp", "udp6"):
        path = f"/proc/{pid}/net/{table}"
        if not os.path.exists(path):
            continue
        for line in open(path).read().splitlines()[1:]:
            fields = line.split()
            if f"socket:[{fields[9]}]" not in inodes:
                continue
            hex_ip, hex_port = fields[1].split(":")
            raw = bytes.fromhex(hex_ip)  # /proc prints the address in host (little-endian) 32-bit words
            raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
            found.append((str(ipaddress.ip_address(raw)), int(hex_port, 16)))
    return found


def _local_ipv4_addresses() -> set[str]:
    """Addresses of this host's IPv4 interfaces (the LOCAL entries of /proc/net/fib_trie)."""
    addresses, last = set(), None
    for line in open("/proc/net/fib_trie"):
        if "|--" in line:
            last = line.split()[-1]
        elif "/32 host LOCAL" in line and last:
            addresses.add(last)
    return addresses


def _fastdds_segments(pid: int) -> dict[str, int]:
    """``/dev/shm/fastdds_*`` data segments mapped by ``pid`` -> mapping size (bytes)."""
    sizes: dict[str, int] = {}
    for line in open(f"/proc/{pid}/maps"):
        name = line.split()[-1]
        if name.startswith("/dev/shm/fastdds_") and "port" not in name.rsplit("/", 1)[-1]:
            lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
            sizes[name] = max(sizes.get(name, 0), hi - lo)
    return sizes


def _inspect(pid: int, seen: dict) -> Callable[[], None]:
    """Record the running publisher's sockets and SHM segments into ``seen``.

    The segments are opened now (they stay readable after the publisher unlinks them); the
    returned function searches them for image bytes, called after the measurement so the
    search never holds the GIL while the subscriber must keep up with the images.
    """
    seen["udp"], seen["segments"] = _udp_sockets(pid), _fastdds_segments(pid)
    files = {}
    for name in seen["segments"]:
        try:
            files[name] = open(name, "rb")
        except OSError:  # segment unlinked meanwhile
            pass

    def scan() -> None:
        seen["with_images"] = set()
        for name, f in files.items():
            with f:
                if PATTERN in f.read():
                    seen["with_images"].add(name)

    return scan


def _loopback_tx_bytes() -> int:
    """Bytes sent over the loopback interface so far (all processes of the host)."""
    return int(open("/sys/class/net/lo/statistics/tx_bytes").read())


def _off_loopback(sockets: list[tuple[str, int]]) -> list[tuple[str, int]]:
    """Sockets bound to a wildcard or non-loopback address (0.0.0.0 counts as off loopback)."""
    return [(ip, port) for ip, port in sockets if not ipaddress.ip_address(ip).is_loopback]


@pytest.fixture(scope="module")
def reliable_run():
    seen: dict = {}
    scans: list[Callable[[], None]] = []

    def inspect(pid: int) -> None:  # the publisher is up, matched, and has sent images
        scans.append(_inspect(pid, seen))

    lo_before = _loopback_tx_bytes()
    # flow-controlled (each image acknowledged before the next, a reader history for all of them):
    # a reader starved of CPU by a loaded machine delays the images but cannot lose one
    res = measure("reliable", count=COUNT, rate=RATE, width=WIDTH, height=HEIGHT, depth=5, on_running=inspect,
                  reader_depth=COUNT, ack_each=True)
    seen["lo_tx_bytes"] = _loopback_tx_bytes() - lo_before
    for scan in scans:
        scan()
    return res, seen


def test_full_size_images_between_processes(reliable_run):
    """Reliable, writer depth 5, each image acknowledged before the next, over SHM: every image arrives
    intact (at most 10 Hz: a loaded machine only slows it down)."""
    res, seen = reliable_run
    assert res.returncode == 0, f"publisher failed: {res.stderr[-500:]}"
    assert res.sent == COUNT
    assert not res.corrupted, f"corrupted images: {res.corrupted}"
    assert res.received == COUNT, f"only {res.received}/{COUNT} images arrived"
    segments = seen.get("segments", {})
    big = {name for name, size in segments.items() if size >= SEGMENT_BYTES}
    assert big, f"no 64 MiB SHM segment mapped by the publisher ({segments})"
    # the image bytes sit in the 64 MiB segment (the publisher writes, the reader maps it);
    # a UDP path would leave them in no segment, the rmw's 512 KiB one cannot hold them
    assert seen.get("with_images") and seen["with_images"] <= big, seen
    # and not over UDP: the whole host sent far less over loopback than the images weigh
    image_bytes = res.received * 3 * WIDTH * HEIGHT
    assert seen["lo_tx_bytes"] < 0.25 * image_bytes, (seen["lo_tx_bytes"], image_bytes)
    print("\n" + res.row("reliable", RATE))


def test_publisher_listens_on_loopback_only(reliable_run):
    """Every RTPS listening port is bound to 127.0.0.1 by the profile's loopback UDP transport.

    Off loopback there may only be the send-only sockets of the UDPv4 transport that
    rmw_fastrtps_cpp adds under LOCALHOST: one wildcard and one per interface address,
    on kernel-chosen (ephemeral) ports, never on an RTPS port of the domain.
    """
    _, seen = reliable_run
    sockets = seen["udp"]
    loopback = [s for s in sockets if ipaddress.ip_address(s[0]).is_loopback]
    assert loopback, f"no loopback UDP socket: the profile's UDP transport was not used ({sockets})"
    lo_port, hi_port = map(int, open("/proc/sys/net/ipv4/ip_local_port_range").read().split())
    off = _off_loopback(sockets)
    interfaces = {ip for ip in _local_ipv4_addresses() if not ipaddress.ip_address(ip).is_loopback}
    assert all(ip in interfaces | {"0.0.0.0"} for ip, _ in off), off
    assert len(off) <= 1 + len(interfaces), off
    assert all(lo_port <= port <= hi_port for _, port in off), off
    assert not {port for _, port in off} & {port for _, port in loopback}, sockets


@pytest.mark.xfail(strict=True, reason="rmw_fastrtps_cpp 9.3.3 appends an unrestricted UDPv4 transport under "
                                       "LOCALHOST; its send sockets bind 0.0.0.0 and each interface address")
def test_publisher_owns_no_socket_off_loopback(reliable_run):
    """The guide's full requirement; XPASS (a failure, strict) once the rmw stops adding the transport."""
    _, seen = reliable_run
    assert not _off_loopback(seen["udp"]), seen["udp"]


def test_local_dds_env_settings():
    base = {"ROS_LOCALHOST_ONLY": "1", "ROS_STATIC_PEERS": "10.0.0.7", "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
            "FASTRTPS_DEFAULT_PROFILES_FILE": "/elsewhere.xml", "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
            "ROS_DOMAIN_ID": "42", "KEEP": "me"}
    env = ros_env.local_dds_env(base=base)
    assert not {"ROS_LOCALHOST_ONLY", "ROS_STATIC_PEERS", "FASTDDS_BUILTIN_TRANSPORTS",
                "FASTRTPS_DEFAULT_PROFILES_FILE"} & set(env)
    assert env["ROS_DOMAIN_ID"] == "42" and env["KEEP"] == "me"  # a parent's domain is handed down
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert Path(env["FASTDDS_DEFAULT_PROFILES_FILE"]).name == "fastdds_shm.xml"
    assert ros_env.local_dds_env(domain_id=7, base=base)["ROS_DOMAIN_ID"] == "7"
    fresh = ros_env.local_dds_env(base={})
    assert 1 <= int(fresh["ROS_DOMAIN_ID"]) <= 100


def test_profile_shm_first_and_udp_on_loopback():
    import xml.etree.ElementTree as ET

    ns = {"f": "http://www.eprosima.com"}
    root = ET.parse(ros_env.local_dds_env(base={})["FASTDDS_DEFAULT_PROFILES_FILE"]).getroot()
    transports = {t.findtext("f:transport_id", namespaces=ns): t for t in root.findall(".//f:transport_descriptor", ns)}
    participant = root.find(".//f:participant[@is_default_profile='true']", ns)
    assert participant.findtext("f:rtps/f:useBuiltinTransports", namespaces=ns) == "false"
    used = [t.text for t in participant.findall("f:rtps/f:userTransports/f:transport_id", ns)]
    assert [transports[t].findtext("f:type", namespaces=ns) for t in used] == ["SHM", "UDPv4"]  # SHM first
    assert int(transports[used[0]].findtext("f:segment_size", namespaces=ns)) >= SEGMENT_BYTES
    allowed = [i.get("name") for i in transports[used[1]].findall("f:interfaces/f:allowlist/f:interface", ns)]
    assert allowed == ["127.0.0.1"]
