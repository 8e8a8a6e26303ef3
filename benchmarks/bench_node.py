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

"""Node benchmark: latency (pair arrival -> Path) and keeping up with full-size stereo input.

    .venv/bin/python benchmarks/bench_node.py [--rate 10] [--seconds 20] [--scenario 1x]

Renders ``--distinct`` frames of a moving synthetic thread (1536x1024, ``generate_sequence``),
starts ``suture_perception_node`` as its own process with ``node.tracking: true``, clicks
tip and grasp once, then publishes the pairs (played forwards and backwards so the motion
stays continuous) at ``--rate`` Hz with fresh stamps for ``--seconds`` s. It reports

* the node's own latency from the arrival of a pair's second image to its published Path
  (``latency_ms_*`` of ``/diagnostics``, last 200 Paths) and the end-to-end latency seen
  here (publish -> Path received, includes DDS transport of the images and the Path);
* whether the node keeps up: Paths per published pair, pairs dropped from the node's
  drop-oldest work queue, the largest work-queue / synchroniser-queue length sampled, and
  the node process's RSS at the start and the end (no growth = no queueing up).

Prints a Markdown table. Numbers on a loaded 2-core machine are pessimistic.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from suture_perception.ros import ros_env  # noqa: E402
from suture_perception.tools.processes import stop_process  # noqa: E402


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=10.0, help="stereo pairs per second")
    ap.add_argument("--seconds", type=float, default=20.0, help="duration of the stream")
    ap.add_argument("--scenario", default="1x")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--distinct", type=int, default=8, help="distinct rendered frames (ping-pong)")
    args = ap.parse_args()

    env = ros_env.apply()
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from nav_msgs.msg import Path as PathMsg
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image

    from suture_perception.ros.conversions import model_to_camera_info, ns_to_stamp, numpy_to_image, stamp_to_ns
    from suture_perception.synth import generate_sequence

    print(f"rendering {args.distinct} frames of a moving thread ({args.scenario}, seed {args.seed}) ...",
          flush=True)
    scenes = generate_sequence(args.scenario, args.seed, args.distinct, "move")
    order = list(range(len(scenes))) + list(range(len(scenes) - 2, 0, -1))
    rig = scenes[0].calib
    frame_id = "left_camera_optical_frame"
    msgs = [(numpy_to_image(s.left, frame_id), numpy_to_image(s.right, "right_camera_optical_frame"))
            for s in scenes]
    infos = (model_to_camera_info(rig.left, frame_id), model_to_camera_info(rig.right, "right_camera_optical_frame"))
    h, w = scenes[0].left.shape[:2]

    log = open("/tmp/bench_node.log", "w")
    proc = subprocess.Popen([sys.executable, "-m", "suture_perception.ros.node", "--ros-args",
                             "-p", "node.tracking:=true", "-p", "node.diagnostics_period:=0.5"],
                            env=env, stdout=log, stderr=subprocess.STDOUT, cwd=REPO)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_node_client", context=ctx)
    sent: dict[int, float] = {}
    paths: list[tuple[int, float, int]] = []  # (stamp, received wall ns, poses)
    diags: list[dict[str, str]] = []

    def on_path(msg):
        paths.append((stamp_to_ns(msg.header.stamp), time.time_ns(), len(msg.poses)))

    def on_diag(msg):
        for s in msg.status:
            if s.name.startswith("suture_perception"):
                diags.append({kv.key: kv.value for kv in s.values} | {"_message": s.message})

    node.create_subscription(PathMsg, "/suture_perception/thread_path", on_path, 50)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    pubs = [node.create_publisher(Image, "left/image_raw", qos_profile_sensor_data),
            node.create_publisher(Image, "right/image_raw", qos_profile_sensor_data),
            node.create_publisher(CameraInfo, "left/camera_info", qos_profile_sensor_data),
            node.create_publisher(CameraInfo, "right/camera_info", qos_profile_sensor_data)]
    clicks = node.create_publisher(PointStamped, "clicks", QoSProfile(depth=10))
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    stop = threading.Event()  # the spin loop ends (and is joined) before the executor shuts down

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 30
        while any(p.get_subscription_count() == 0 for p in pubs + [clicks]) and time.monotonic() < deadline:
            time.sleep(0.05)
        if proc.poll() is not None or any(p.get_subscription_count() == 0 for p in pubs):
            print("node did not come up; see /tmp/bench_node.log", file=sys.stderr)
            return 1
        time.sleep(0.5)

        def publish(k: int) -> int:
            stamp = time.time_ns()
            left, right = msgs[order[k % len(order)]]
            for m in (left, right, *infos):
                m.header.stamp = ns_to_stamp(stamp)
            sent[stamp] = time.monotonic()
            pubs[2].publish(infos[0])
            pubs[3].publish(infos[1])
            pubs[0].publish(left)
            pubs[1].publish(right)
            return stamp

        first = publish(0)
        time.sleep(0.2)
        tip, grasp = scenes[order[0]].truth["clicks"]["tip"], scenes[order[0]].truth["clicks"]["grasp"]
        for u, v in (tip, grasp):
            c = PointStamped()
            c.header.frame_id, c.header.stamp = frame_id, ns_to_stamp(first)
            c.point.x, c.point.y = float(u), float(v)
            clicks.publish(c)
        wait = time.monotonic() + 20
        while not paths and time.monotonic() < wait:
            time.sleep(0.02)
        if not paths:
            last = diags[-1]["_message"] if diags else "no diagnostics"
            print(f"the first detection failed: {last}", file=sys.stderr)
            return 1
        n_paths0, diag0 = len(paths), len(diags)
        load = os.getloadavg()[0]
        cpu0, wall0 = cpu_s(proc.pid), time.monotonic()
        n = int(round(args.seconds * args.rate))
        period = 1.0 / args.rate
        t_next = time.monotonic()
        stream_stamps = []
        for k in tqdm(range(1, n + 1), desc=f"streaming {w}x{h} pairs at {args.rate:g} Hz", unit="pair"):
            t_next += period
            stream_stamps.append(publish(k))
            if k == n // 4:  # the bounded buffers (pair buffer, DDS histories) are full by now
                rss_start = rss_mib(proc.pid)
            time.sleep(max(0.0, t_next - time.monotonic()))
        stream_s = time.monotonic() - wall0
        cores = (cpu_s(proc.pid) - cpu0) / stream_s
        time.sleep(1.5)
        rss_end = rss_mib(proc.pid)
    finally:
        stop_process(proc, timeout=10)
        stop.set()
        spinner.join(timeout=2.0)
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        ctx.try_shutdown()
        log.close()

    stream = set(stream_stamps)
    got = [(s, r) for s, r, _ in paths[n_paths0:] if s in stream]
    e2e = np.array([(r - s) / 1e6 for s, r in got])
    window = diags[diag0:]
    last = window[-1] if window else {}

    def num(key: str) -> float:
        return float(last.get(key) or "nan")

    def max_of(key: str, part=lambda v: float(v)) -> float:
        vals = [part(d[key]) for d in window if d.get(key)]
        return max(vals) if vals else float("nan")

    sync_max = max_of("sync_queues", lambda v: max(int(x) for x in v.split(",")))
    print()
    print(f"| {w}x{h} stereo, {args.rate:g} Hz, {args.seconds:g} s, tracking, scenario {args.scenario} | value |")
    print("|---|---|")
    rows = [
        ("pairs published", f"{n}"),
        ("Paths received (for streamed pairs)", f"{len(got)} ({100 * len(got) / max(n, 1):.0f}%)"),
        ("node latency arrival -> Path, median (ms, last 200)", f"{num('latency_ms_median'):.1f}"),
        ("of which detect() in the node, median (ms)", f"{num('detect_ms_median'):.1f}"),
        ("end-to-end publish -> Path received, median / p90 / max (ms)",
         f"{np.median(e2e):.1f} / {np.percentile(e2e, 90):.1f} / {e2e.max():.1f}" if e2e.size else "n/a"),
        ("pairs pushed out of the drop-oldest work queue / superseded by a newer pair",
         f"{last.get('frames_dropped', 'n/a')} / {last.get('frames_superseded', 'n/a')}"),
        ("max work queue length sampled (bound = node.work_queue_size)", f"{max_of('work_queue'):.0f}"),
        ("max synchroniser queue length sampled", f"{sync_max:.0f}"),
        ("Paths per second of stream (Hz)", f"{len(got) / stream_s:.2f}"),
        ("node RSS after 1/4 of the stream -> end (MiB)", f"{rss_start:.0f} -> {rss_end:.0f}"),
        ("node CPU use while streaming (cores)", f"{cores:.2f}"),
        ("machine load average at start (2 cores, shared)", f"{load:.1f}"),
        ("final status", last.get("_message", "n/a")),
    ]
    for name, value in rows:
        print(f"| {name} | {value} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
