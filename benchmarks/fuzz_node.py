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

"""Fuzz the real node over real DDS: hostile images, CameraInfos and clicks, valid pairs between.

    .venv/bin/python benchmarks/fuzz_node.py --count 100000 --seed 0 [--calibration-every 1.0]
        [--rate 1500] [--valid-share 0.01] [--min-rejected 0] [--node-env NAME=VALUE ...]
        [--json out.json] [--log /tmp/fuzz_node.log]

Starts ``suture_perception_node`` as its own process (DDS kept on this machine by
``ros_env.apply()``) and sends it ``--count`` hostile messages, seeded and bounded (``--seed``;
images at most ``MAX_IMAGE_BYTES`` unless they have the valid size):

* images: random encodings (valid ones and garbage), sizes, steps, data lengths, endianness
  and frame_ids (blank, whitespace, long, unicode), stamps far in the past and the future;
* CameraInfos from the valid rig with zeros, NaN and inf in K, D, R and P, wrong D lengths,
  unknown models, extreme distortion, odd image sizes, singular or inconsistent P pairs and
  wrong-sign baselines;
* clicks with NaN, inf, huge or negative coordinates, wrong frames, odd stamps, in bursts;
* interleaved at random (``--valid-share`` per hostile message): a valid stereo pair of a synthetic
  scene with its CameraInfos, now and then with the scene's true clicks (a real detection).

``--calibration-every S`` publishes a new valid calibration (the baseline changed by 0.01 %
each time) with a valid pair every ``S`` seconds. A crash (the process ends) is counted and the
node restarted. The node's RSS is sampled every 0.25 s. After the flood one valid case is sent
(the scene's pair and CameraInfos, then its true clicks stamped with the pair) and its Path is
scored against the scene's truth: length within 2 %, grasp within 1 mm (the same case opens the
run: the warm-up then holds a detection's working set). Prints one table (and
``--json``): messages, crashes, internal errors the node caught, RSS start (the largest in the
warm-up, the first ``--warmup`` share of the messages: full buffers and a detection's working
set) / peak after it / end and the growth peak - start, /diagnostics statuses by level,
the valid case, and the Fast DDS shared memory the node's processes left in /dev/shm (then
every stale segment is removed, ``ros_env.remove_stale_shm``). ``--node-env`` adds an environment
variable to the node's process only (an allocator or DDS setting to compare).
"""
from __future__ import annotations

import argparse
import array
import collections
import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from suture_perception.ros import ros_env  # noqa: E402
from suture_perception.tools.processes import stop_process  # noqa: E402

FRAME = "left_camera_optical_frame"
MAX_IMAGE_BYTES = 1 << 18  # hostile images of other sizes stay small: the flood is bounded
ENCODINGS = ["mono8", "mono16", "bgr8", "rgb8", "bgra8", "rgba8", "8UC1", "8UC3", "16UC1", "bayer_rggb8",
             "yuv422", "", "nonsense", "32FC1", "bgr8 ", "\u00fcnicode", "MONO8"]
FRAME_IDS = [FRAME, FRAME, "", " ", "\t", "right", "left camera", "a" * 300, "\u00e9\u00e8", "/left", "\x01"]
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}


# ---------------------------------------------------------------------------- hostile messages
def odd_stamp(rng: np.random.Generator, now_ns: int) -> tuple[int, int]:
    """(sec, nanosec): now, slightly off, zero, far past, far future, or an out-of-range nanosec."""
    kind = rng.integers(8)
    if kind == 0:
        return 0, 0
    if kind == 1:
        return int(rng.integers(0, 1000)), int(rng.integers(0, 10**9))
    if kind == 2:
        return 2**31 - 1, 999_999_999
    if kind == 3:
        return (now_ns + int(rng.uniform(1e6, 1e9) * 1e9)) // 10**9, 0
    if kind == 4:
        return now_ns // 10**9, int(rng.integers(10**9, 2**32))
    sec, nsec = divmod(now_ns + int(rng.normal(0.0, 2e9)), 10**9)
    return max(sec, 0), nsec


def hostile_image(rng: np.random.Generator, now_ns: int, valid_size: tuple[int, int]):
    from sensor_msgs.msg import Image

    msg = Image()
    msg.encoding = str(rng.choice(ENCODINGS))
    channels = int(rng.choice([1, 2, 3, 4]))
    if rng.random() < 0.05:
        w, h = valid_size
    else:
        w, h = int(rng.integers(0, 300)), int(rng.integers(0, 300))
    msg.width, msg.height = w, h
    step = w * channels * int(rng.choice([1, 2]))
    msg.step = int(max(0, step + rng.choice([0, 0, 0, -1, 1, 7, -step])))
    n = msg.step * h
    if rng.random() < 0.3:
        n = int(rng.integers(0, 2 * n + 2))
    n = n if (w, h) == valid_size else min(n, MAX_IMAGE_BYTES)
    msg.data = array.array("B", rng.integers(0, 256, n, dtype=np.uint8).tobytes())
    msg.is_bigendian = int(rng.integers(2))
    msg.header.frame_id = str(rng.choice(FRAME_IDS))
    msg.header.stamp.sec, msg.header.stamp.nanosec = odd_stamp(rng, now_ns)
    return msg


def _odd_number(rng: np.random.Generator) -> float:
    return float(rng.choice([0.0, math.nan, math.inf, -math.inf, 1e300, -1e300, -1.0, 1e-300,
                             float(rng.normal(0.0, 1e4))]))


def hostile_info(rng: np.random.Generator, infos, now_ns: int) -> list[tuple[int, object]]:
    """One or two (side, CameraInfo) made from the valid ``infos`` with one kind of damage."""
    import copy

    side = int(rng.integers(2))
    msg = copy.deepcopy(infos[side])
    msg.header.stamp.sec, msg.header.stamp.nanosec = odd_stamp(rng, now_ns)
    kind = int(rng.integers(9))
    if kind == 0:  # zeros, NaN or inf in K, D, R or P
        name = str(rng.choice(["k", "d", "r", "p"]))
        values = list(getattr(msg, name))
        for _ in range(int(rng.integers(1, 4))):
            if values:
                values[int(rng.integers(len(values)))] = _odd_number(rng)
        setattr(msg, name, values)
    elif kind == 1:  # wrong number of distortion coefficients
        msg.d = [float(v) for v in rng.normal(0.0, 0.1, int(rng.choice([0, 1, 3, 4, 6, 7, 9, 14, 100])))]
    elif kind == 2:
        msg.distortion_model = str(rng.choice(["equidistant", "fisheye", "", "PLUMB_BOB", "x" * 100]))
    elif kind == 3:  # extreme distortion
        msg.d = [float(v) for v in rng.choice([-5.0, -1.0, 1e6, -1e6, 50.0], 5)]
    elif kind == 4:
        msg.width, msg.height = int(rng.choice([0, 1, 100000])), int(rng.choice([0, 1, 100000]))
    elif kind == 5:  # singular projections on both cameras
        out = []
        for s in (0, 1):
            m = copy.deepcopy(infos[s])
            m.p = list(m.p[:8]) + [0.0, 0.0, 0.0, 0.0]
            out.append((s, m))
        return out
    elif kind == 6:  # inconsistent P pair
        msg = copy.deepcopy(infos[1])
        side = 1
        p = list(msg.p)
        p[int(rng.choice([0, 2, 5, 6]))] *= float(rng.uniform(0.5, 2.0))
        msg.p = p
    elif kind == 7:  # wrong-sign (or zero) baseline
        msg = copy.deepcopy(infos[1])
        side = 1
        p = list(msg.p)
        p[3] = -p[3] * float(rng.choice([1.0, 0.0]))
        msg.p = p
    else:  # rotation that is no rotation
        msg.r = [float(v) for v in rng.normal(0.0, 1.0, 9)]
    return [(side, msg)]


def hostile_clicks(rng: np.random.Generator, now_ns: int, size: tuple[int, int]):
    from geometry_msgs.msg import PointStamped

    out = []
    for _ in range(int(rng.choice([1, 1, 1, 2, 5, 30]))):  # bursts now and then
        msg = PointStamped()
        for axis, extent in (("x", size[0]), ("y", size[1])):
            setattr(msg.point, axis, _odd_number(rng) if rng.random() < 0.5 else float(rng.uniform(-10, extent + 10)))
        msg.header.frame_id = str(rng.choice([FRAME, FRAME, "", "other_frame", " "]))
        msg.header.stamp.sec, msg.header.stamp.nanosec = odd_stamp(rng, now_ns)
        out.append(msg)
    return out


# ---------------------------------------------------------------------------- the node process
def rss_mib(pid: int, key: str = "VmRSS") -> float:
    """``VmRSS`` (or ``RssAnon``, ``RssShmem``: private memory, touched pages of the Fast DDS
    shared-memory segments) of a process in MiB."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        pass
    return float("nan")


def own_segments(pid: int) -> set[str]:
    """The Fast DDS shared-memory segments (not the ports, which peers share) process ``pid`` maps."""
    try:
        lines = Path(f"/proc/{pid}/maps").read_text().splitlines()
    except (FileNotFoundError, ProcessLookupError):
        return set()
    return {line.split()[-1] for line in lines if "/dev/shm/fastdds_" in line and "_port" not in line}


class NodeProcess:
    """``suture_perception_node`` as a child process, its log appended to ``log``; RSS sampled."""

    def __init__(self, env: dict, log: Path, params: tuple[str, ...] = ()):
        self.env, self.log_path, self.params = env, log, params  # params: extra NAME:=VALUE ROS parameters
        self.log = open(log, "a")
        self.proc: subprocess.Popen | None = None
        self.rss: list[tuple[float, ...]] = []  # (time.monotonic(), VmRSS, RssAnon, RssShmem MiB)
        self.segments: set[str] = set()  # the node's own Fast DDS segments in /dev/shm (not ports)
        self._stop = threading.Event()
        self.start()
        threading.Thread(target=self._sample, daemon=True).start()

    def start(self) -> None:
        extra = [a for p in self.params for a in ("-p", p)]
        self.proc = subprocess.Popen([sys.executable, "-m", "suture_perception.ros.node", "--ros-args",
                                      "-p", "node.diagnostics_period:=0.5", *extra],
                                     env=self.env, stdout=self.log, stderr=subprocess.STDOUT, cwd=REPO)

    def _sample(self) -> None:
        while not self._stop.wait(0.25):
            proc = self.proc
            if proc is not None and proc.poll() is None:
                self.rss.append((time.monotonic(), rss_mib(proc.pid), rss_mib(proc.pid, "RssAnon"),
                                 rss_mib(proc.pid, "RssShmem")))
                if len(self.rss) % 20 == 1:
                    self.segments |= own_segments(proc.pid)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def cpu_s(self) -> float:
        """User + system CPU seconds of the node process so far."""
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (FileNotFoundError, ProcessLookupError):
            return math.nan

    def stop(self) -> int | None:
        self._stop.set()
        self.cpu_at_stop = self.cpu_s()
        stop_process(self.proc, timeout=15)
        self.log.close()
        return self.proc.returncode


# ---------------------------------------------------------------------------- the client
class Client:
    """Publishers to the node's inputs, subscribers to its Path, grasp pose and /diagnostics."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped, PoseStamped
        from nav_msgs.msg import Path as PathMsg
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import CameraInfo, Image

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("fuzz_node_client", context=self.ctx)
        n = self.node
        self.images = [n.create_publisher(Image, f"{s}/image_raw", qos_profile_sensor_data) for s in ("left", "right")]
        self.infos = [n.create_publisher(CameraInfo, f"{s}/camera_info", qos_profile_sensor_data)
                      for s in ("left", "right")]
        self.clicks = n.create_publisher(PointStamped, "clicks", QoSProfile(depth=50))
        self.levels: collections.Counter = collections.Counter()
        self.messages: collections.Counter = collections.Counter()
        self.values: dict[str, str] = {}
        self.publish_failures = 0
        self.paths: dict[int, object] = {}
        self.grasps: dict[int, object] = {}
        self._lock = threading.Lock()
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)
        n.create_subscription(PathMsg, "/suture_perception/thread_path", lambda m: self._keep(self.paths, m), 10)
        n.create_subscription(PoseStamped, "/suture_perception/grasp_pose", lambda m: self._keep(self.grasps, m), 10)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(n)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def _keep(self, store: dict, msg) -> None:
        from suture_perception.ros.conversions import stamp_to_ns

        with self._lock:
            store[stamp_to_ns(msg.header.stamp)] = msg

    def _on_diag(self, msg) -> None:
        with self._lock:
            for s in msg.status:
                if s.name.startswith("suture_perception"):
                    level = LEVELS.get(s.level[0] if isinstance(s.level, bytes) else int(s.level), "?")
                    self.levels[level] += 1
                    self.messages[(level, s.message.split(":")[0][:60])] += 1
                    self.values = {kv.key: kv.value for kv in s.values}

    def send(self, publisher, msg) -> None:
        """``publisher.publish(msg)``; a failure (a reliable history full while the node is behind)
        is counted, not fatal."""
        try:
            publisher.publish(msg)
        except Exception:  # noqa: BLE001 - rclpy's RCLError
            self.publish_failures += 1

    def rejected(self) -> int:
        """The node's count of rejected messages, from its last /diagnostics."""
        with self._lock:
            return int(self.values.get("rejected_messages") or 0)

    def matched(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in self.images + self.infos + [self.clicks])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.ctx.try_shutdown()


def wait_for(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


# ---------------------------------------------------------------------------- valid input
class ValidScene:
    """The synthetic scene's pair and CameraInfos as messages; ``calibration(k)`` is its k-th
    variant (baseline x (1 + 1e-4 k)), a new calibration for the node each time."""

    def __init__(self, scene):
        from suture_perception.ros.conversions import model_to_camera_info, numpy_to_image

        self.scene = scene
        self.left = numpy_to_image(scene.left, FRAME)
        self.right = numpy_to_image(scene.right, "right_camera_optical_frame")
        self.infos = (model_to_camera_info(scene.calib.left, FRAME),
                      model_to_camera_info(scene.calib.right, "right_camera_optical_frame"))
        self.size = (scene.left.shape[1], scene.left.shape[0])

    def calibration(self, k: int):
        import copy

        right = copy.deepcopy(self.infos[1])
        p = list(right.p)
        p[3] *= 1.0 + 1e-4 * k
        right.p = p
        return self.infos[0], right

    def publish(self, client: Client, stamp_ns: int, infos=None) -> None:
        from suture_perception.ros.conversions import ns_to_stamp

        infos = infos or self.infos
        for m in (self.left, self.right, *infos):
            m.header.stamp = ns_to_stamp(stamp_ns)
        for pub, msg in zip(client.infos + client.images, (*infos, self.left, self.right)):
            client.send(pub, msg)

    def click(self, client: Client, stamp_ns: int) -> None:
        from geometry_msgs.msg import PointStamped

        from suture_perception.ros.conversions import ns_to_stamp

        for name in ("tip", "grasp"):
            msg = PointStamped()
            msg.header.frame_id, msg.header.stamp = FRAME, ns_to_stamp(stamp_ns)
            msg.point.x, msg.point.y = (float(c) for c in self.scene.truth["clicks"][name])
            client.send(client.clicks, msg)


# ---------------------------------------------------------------------------- the run
def send_hostile(rng: np.random.Generator, client: Client, valid: ValidScene) -> int:
    """One hostile step (an image, CameraInfos or a burst of clicks); returns the messages sent."""
    now = time.time_ns()
    kind = rng.random()
    if kind < 0.5:
        client.send(client.images[int(rng.integers(2))], hostile_image(rng, now, valid.size))
        return 1
    if kind < 0.75:
        msgs = hostile_info(rng, valid.infos, now)
        for side, msg in msgs:
            client.send(client.infos[side], msg)
        return len(msgs)
    msgs = hostile_clicks(rng, now, valid.size)
    for msg in msgs:
        client.send(client.clicks, msg)
    return len(msgs)


def restart_after_crash(node: NodeProcess, client: Client, crashes: list, sent: int) -> None:
    crashes.append({"after_messages": sent, "returncode": node.proc.returncode})
    print(f"node crashed (exit {node.proc.returncode}) after {sent} messages; restarting", flush=True)
    node.start()
    wait_for(client.matched, 30.0)


class Extension:
    """Past ``--count``: go on until the node has rejected ``min_rejected`` messages (its
    diagnostics count), at most ``timeout`` s more, so a loaded machine that loses most of the
    best-effort flood still delivers the hostile input the run is about."""

    def __init__(self, min_rejected: int, timeout: float):
        self.min_rejected, self.timeout, self.deadline = min_rejected, timeout, None

    def wanted(self, client: Client) -> bool:
        if self.deadline is None:
            self.deadline = time.monotonic() + self.timeout
        return client.rejected() < self.min_rejected and time.monotonic() < self.deadline


def flood(args, client: Client, node: NodeProcess, valid: ValidScene) -> dict:
    rng = np.random.default_rng(args.seed)
    sent, valid_pairs, calibrations, crashes, steps = 0, 0, 0, [], 0
    warm_n = max(1, int(args.warmup * args.count))
    t0 = time.monotonic()
    warm_t, next_calib = None, t0 + (args.calibration_every or math.inf)
    next_valid = int(rng.geometric(args.valid_share)) if args.valid_share > 0 else math.inf
    more = Extension(args.min_rejected, args.min_rejected_timeout)
    while sent < args.count or more.wanted(client):
        if sent >= next_valid:  # a valid pair, now and then with the true clicks
            stamp = time.time_ns()
            valid.publish(client, stamp)
            valid_pairs += 1
            if rng.random() < 0.2:
                valid.click(client, stamp)
            next_valid = sent + int(rng.geometric(args.valid_share))
        else:
            sent += send_hostile(rng, client, valid)
        if warm_t is None and sent >= warm_n:
            warm_t = time.monotonic()
        if time.monotonic() >= next_calib:
            calibrations += 1
            valid.publish(client, time.time_ns(), valid.calibration(calibrations))
            next_calib += args.calibration_every
        steps += 1
        if steps % 50 == 0:
            if not node.alive():
                restart_after_crash(node, client, crashes, sent)
            ahead = t0 + sent / args.rate - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
    return {"messages": sent, "valid_pairs": valid_pairs, "new_calibrations": calibrations,
            "crashes": crashes, "flood_s": time.monotonic() - t0, "warm_t": warm_t or t0,
            "end_t": time.monotonic()}


def reset(client: Client) -> bool:
    from std_srvs.srv import Trigger

    cli = client.node.create_client(Trigger, "/suture_perception/reset")
    ok = cli.wait_for_service(timeout_sec=60.0)
    if ok:
        future = cli.call_async(Trigger.Request())
        ok = wait_for(future.done, 60.0) and future.result().success
    return ok


def valid_case(client: Client, valid: ValidScene, timeout: float) -> dict:
    """Once the node has drained the flood (its count of rejected messages still for 2 s), ~/reset
    (drops a hostile lone tip click the operator would not know of), then the scene's CameraInfos,
    pair and true clicks; the Path scored against the truth."""
    from suture_perception.synth import grasp_truth

    rejected = client.rejected
    last, quiet_since, deadline = rejected(), time.monotonic(), time.monotonic() + timeout
    while time.monotonic() - quiet_since < 2.0 and time.monotonic() < deadline:  # the node has drained
        time.sleep(0.25)
        if rejected() != last:
            last, quiet_since = rejected(), time.monotonic()
    out = {"reset": reset(client)}
    for side in (0, 1):  # the calibration ahead of the pair (best effort: again with the pair)
        client.send(client.infos[side], valid.infos[side])
    time.sleep(0.3)
    stamp = time.time_ns()
    for _ in range(3):  # best-effort images: the same pair (same stamp) a few times
        valid.publish(client, stamp)
        time.sleep(0.1)
    valid.click(client, stamp)
    got = wait_for(lambda: stamp in client.paths and stamp in client.grasps, timeout)
    if not got:
        return out | {"ok": False, "error": f"no Path in {timeout:g} s; last status: {client.values.get('last_error')}"}
    path, grasp = client.paths[stamp], client.grasps[stamp]
    pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in path.poses])
    g = grasp_truth(valid.scene.truth)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    pos = grasp.pose.position
    out.update(length_error_pct=100.0 * abs(length - g["length"]) / g["length"],
               grasp_error_mm=1e3 * float(np.linalg.norm(np.array([pos.x, pos.y, pos.z]) - np.asarray(g["point"]))),
               frame_id=path.header.frame_id)
    out["ok"] = bool(out["length_error_pct"] <= 2.0 and out["grasp_error_mm"] <= 1.0 and out["frame_id"] == FRAME)
    return out


def report(args, run: dict, case: dict, node: NodeProcess, client: Client, shm_left: int, log_text: str) -> dict:
    def figures(column: int) -> dict:
        """first sample; start: the largest during the warm-up (buffers full, a detection's working
        set); peak: the largest after it, in the flood; end: the last (after the valid case)."""
        warm = [r[column] for r in node.rss if r[0] < run["warm_t"]]
        flood_part = [r[column] for r in node.rss if run["warm_t"] <= r[0] <= run["end_t"]]
        peak = max(flood_part or [math.nan])
        start = max(warm or [math.nan])
        half = len(flood_part) // 2
        return {"first": node.rss[0][column] if node.rss else math.nan, "start": start, "peak": peak,
                "end": node.rss[-1][column] if node.rss else math.nan, "growth": peak - start,
                "halves": [max(flood_part[:half] or [math.nan]), max(flood_part[half:] or [math.nan])]}
    values = client.values
    result = {
        "seed": args.seed, "messages": run["messages"], "valid_pairs": run["valid_pairs"],
        "new_calibrations": run["new_calibrations"], "flood_s": round(run["flood_s"], 1),
        "crashes": len(run["crashes"]), "crash_details": run["crashes"], "first_case_ok": run["first_case_ok"],
        "internal_errors_caught": int(values.get("internal_errors") or 0),
        "tracebacks_in_log": log_text.count("Traceback"),
        "node_rejected_messages": int(values.get("rejected_messages") or 0),
        "node_images_received": int(values.get("images_left") or 0) + int(values.get("images_right") or 0),
        "node_pairs": int(values.get("pairs") or 0), "node_detections": int(values.get("detections") or 0),
        "rss_mib": figures(1), "rss_anon_mib": figures(2), "rss_shmem_mib": figures(3),
        "diagnostics_by_level": dict(client.levels),
        "top_statuses": [[lvl, text, n] for (lvl, text), n in client.messages.most_common(12)],
        "node_cpu_s": round(node.cpu_at_stop, 1), "valid_case": case, "shm_left_bytes": shm_left,
        "node_segments_seen": len(node.segments),
        "publish_failures": client.publish_failures,
    }
    r, a, m = result["rss_mib"], result["rss_anon_mib"], result["rss_shmem_mib"]
    rows = [("hostile messages sent", result["messages"]), ("valid pairs interleaved", result["valid_pairs"]),
            ("new calibrations (--calibration-every)", result["new_calibrations"]),
            ("flood duration (s) / node CPU (s)", f"{result['flood_s']} / {result['node_cpu_s']}"),
            ("crashes", result["crashes"]),
            ("publishes that failed in the fuzzer (reliable clicks while the node is behind)",
             result["publish_failures"]),
            ("internal errors caught by the node / tracebacks in its log",
             f"{result['internal_errors_caught']} / {result['tracebacks_in_log']}"),
            ("images received by the node / messages it rejected",
             f"{result['node_images_received']} / {result['node_rejected_messages']}"),
            ("stereo pairs / detections", f"{result['node_pairs']} / {result['node_detections']}"),
            ("RSS MiB: first / start (max in warm-up) / peak after / end; growth",
             f"{r['first']:.0f} / {r['start']:.0f} / {r['peak']:.0f} / {r['end']:.0f}; {r['growth']:+.0f}"),
            ("of which private (RssAnon)",
             f"{a['first']:.0f} / {a['start']:.0f} / {a['peak']:.0f} / {a['end']:.0f}; {a['growth']:+.0f}"),
            ("RSS MiB, largest in the 1st / 2nd half of the flood after the warm-up",
             f"{r['halves'][0]:.0f} / {r['halves'][1]:.0f}; RssAnon {a['halves'][0]:.0f} / {a['halves'][1]:.0f}"),
            ("of which DDS shared memory (RssShmem)",
             f"{m['first']:.0f} / {m['start']:.0f} / {m['peak']:.0f} / {m['end']:.0f}; {m['growth']:+.0f}"),
            ("/diagnostics statuses by level", ", ".join(f"{k} {v}" for k, v in sorted(client.levels.items()))),
            ("valid case after the flood", json.dumps({k: (round(v, 3) if isinstance(v, float) else v)
                                                       for k, v in case.items()})),
            ("Fast DDS shared memory left in /dev/shm (bytes)", shm_left)]
    print(f"\n| fuzz_node.py --count {args.count} --seed {args.seed} --calibration-every "
          f"{args.calibration_every:g} | value |\n|---|---|")
    for name, value in rows:
        print(f"| {name} | {value} |")
    print("\nmost frequent statuses:", *(f"  {lvl} {n:6d}  {text}" for lvl, text, n in result["top_statuses"]),
          sep="\n")
    return result


def node_env(env: dict, items: list[str]) -> dict:
    """``env`` plus the ``NAME=VALUE`` items of ``--node-env``."""
    return dict(env, **dict(item.split("=", 1) for item in items))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=10000, help="hostile messages to send")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=1500.0, help="hostile messages per second (at most)")
    ap.add_argument("--valid-share", type=float, default=0.01, help="valid pairs per hostile message (on average)")
    ap.add_argument("--min-rejected", type=int, default=0,
                    help="after --count, go on until the node has rejected this many messages")
    ap.add_argument("--min-rejected-timeout", type=float, default=120.0, help="s to go on at most for --min-rejected")
    ap.add_argument("--calibration-every", type=float, default=0.0, help="s between new calibrations (0: none)")
    ap.add_argument("--warmup", type=float, default=0.2, help="share of the messages before RSS 'start'")
    ap.add_argument("--scenario", default="1x")
    ap.add_argument("--scene-seed", type=int, default=1)
    ap.add_argument("--valid-timeout", type=float, default=60.0, help="s to wait for the valid case's Path")
    ap.add_argument("--node-env", action="append", default=[], metavar="NAME=VALUE",
                    help="environment variable for the node's process only (repeatable)")
    ap.add_argument("--json", type=Path, help="write the figures here")
    ap.add_argument("--log", type=Path, default=Path("/tmp/fuzz_node.log"), help="the node's log")
    args = ap.parse_args()

    env = ros_env.apply()
    from suture_perception.synth import generate_scene

    valid = ValidScene(generate_scene(args.scenario, args.scene_seed))
    args.log.write_text("")
    node = NodeProcess(node_env(env, args.node_env), args.log)
    client = Client()
    try:
        if not wait_for(client.matched, 60.0) or not node.alive():
            print(f"the node did not come up; see {args.log}", file=sys.stderr)
            return 1
        first = valid_case(client, valid, args.valid_timeout)  # warm-up: a detection's working set
        run = flood(args, client, node, valid)
        run["first_case_ok"] = bool(first.get("ok"))
        case = valid_case(client, valid, args.valid_timeout)
        if not node.alive():
            restart_after_crash(node, client, run["crashes"], run["messages"])
        time.sleep(1.0)  # the last /diagnostics and RSS samples
    finally:
        node.stop()
        client.close()
    left = [Path(m) for m in node.segments if Path(m).exists()]  # what the node's processes left
    shm_left = sum(p.stat().st_size for p in left)
    ros_env.remove_stale_shm(min_age_s=0.0)
    result = report(args, run, case, node, client, shm_left, args.log.read_text(errors="replace"))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, default=float))
    return 0 if not result["crashes"] and case.get("ok") else 3


if __name__ == "__main__":
    sys.exit(main())
