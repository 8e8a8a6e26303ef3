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

"""End-to-end demo: synthetic scene -> rosbag2 -> ``suture_perception_node`` -> 3D thread.

    python -m suture_perception.tools.demo --out demo_out     (``make demo``)

1. renders a synthetic stereo scene (``synth.generate_scene``) and writes a bag of it
   (``bag_write.write_stereo_bag``: ``--frames`` pairs at ``--rate`` Hz, the tip and grasp clicks
   of the scene's simulated operator inside, on frame 1);
2. starts the node as its own process (``ros_env.local_dds_env()``: localhost, private
   domain, shared-memory transport; its log goes to ``OUT/node.log``);
3. replays the bag through DDS (``replay.replay``) while subscribed to the node's outputs;
4. prints the thread length and the grasp pose next to the ground truth and saves
   ``OUT/overlay.png`` (the node's ``~/debug_image``) and ``OUT/thread_3d.png`` (received
   Path against the true centreline).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ..ros import ros_env
from .cli import run_reporting
from .processes import stop_process
from ..errors import InputError, NotFoundError


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m suture_perception.tools.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="output folder for the PNGs and the node log")
    ap.add_argument("--scenario", default="1x", help="synthetic scenario (default 1x)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=30, help="stereo pairs in the bag (default 30)")
    ap.add_argument("--rate", type=float, default=15.0, help="pairs per second (default 15)")
    ap.add_argument("--timeout", type=float, default=60.0, help="give up after this many seconds")
    return ap.parse_args(argv)


def make_bag(path: Path, scene, frames: int, rate: float) -> int:
    """Write the demo bag; returns the stamp (ns) of the clicked frame."""
    from ..ros.bag_write import Click, StereoFrame, write_stereo_bag

    period = int(round(1e9 / rate))
    t0 = time.time_ns() // period * period
    stereo = [StereoFrame(t0 + i * period, scene.left, scene.right, scene.calib.left, scene.calib.right)
              for i in range(frames)]
    clicked = t0 + period
    tip, grasp = scene.truth["clicks"]["tip"], scene.truth["clicks"]["grasp"]
    clicks = [Click(clicked + period // 3, clicked, *tip), Click(clicked + 2 * period, clicked, *grasp)]
    write_stereo_bag(path, stereo, clicks)
    return clicked


def plot_3d(path_points: np.ndarray, truth: np.ndarray, out: Path) -> None:
    """Received Path (metres) against the true centreline, in millimetres."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(*(truth * 1e3).T, color="0.6", lw=3, label="ground truth")
    ax.plot(*(path_points * 1e3).T, color="tab:blue", lw=1.5, label="~/thread_path")
    ax.scatter(*(path_points[0] * 1e3), color="red", label="tip")
    ax.scatter(*(path_points[-1] * 1e3), color="green", label="grasp")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.invert_yaxis()  # optical frame: y down
    ax.legend(loc="upper left")
    ax.set_title("suture thread, left camera optical frame")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from .overlay import write_png
    from ..synth import generate_scene, grasp_truth

    if args.frames < 3 or not 0.5 <= args.rate <= 60:
        raise InputError("need --frames >= 3 and 0.5 <= --rate <= 60")
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create {out}: {exc.strerror}") from None
    print(f"rendering scene {args.scenario!r} seed {args.seed} ...", flush=True)
    scene = generate_scene(args.scenario, args.seed)
    env = ros_env.apply()  # this process and the node share the private domain
    with tempfile.TemporaryDirectory(prefix="suture_demo_") as tmp:
        bag = Path(tmp) / "demo_bag"
        clicked = make_bag(bag, scene, args.frames, args.rate)
        print(f"bag: {args.frames} pairs at {args.rate:g} Hz, clicks on the frame stamped {clicked}", flush=True)
        log = open(out / "node.log", "w", encoding="utf-8")
        node_proc = subprocess.Popen([sys.executable, "-m", "suture_perception.ros.node"], env=env,
                                     stdout=log, stderr=subprocess.STDOUT)
        try:
            received = replay_and_collect(bag, args.timeout, node_proc)
        finally:
            stop_process(node_proc)
            log.close()
    path_msg, grasp_msg, debug = received
    pts = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in path_msg.poses])
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    designated = grasp_truth(scene.truth)  # the centreline point the grasp click designates
    truth_len = designated["length"]
    g = grasp_msg.pose
    grasp = np.array([g.position.x, g.position.y, g.position.z])
    grasp_err = float(np.linalg.norm(grasp - np.asarray(designated["point"])))
    q = g.orientation
    print(f"frame {path_msg.header.frame_id!r}, stamp {path_msg.header.stamp.sec}.{path_msg.header.stamp.nanosec:09d}")
    print(f"thread length (polyline of ~/thread_path): {length * 1e3:.2f} mm   truth {truth_len * 1e3:.2f} mm"
          f"   error {100 * (length - truth_len) / truth_len:+.2f}%")
    print(f"grasp position: ({grasp[0] * 1e3:.2f}, {grasp[1] * 1e3:.2f}, {grasp[2] * 1e3:.2f}) mm"
          f"   error {grasp_err * 1e3:.3f} mm")
    print(f"grasp orientation (x, y, z, w): ({q.x:.4f}, {q.y:.4f}, {q.z:.4f}, {q.w:.4f})")
    if debug is not None:
        from ..ros.conversions import image_to_numpy

        write_png(out / "overlay.png", image_to_numpy(debug))
    plot_3d(pts, np.asarray(scene.truth["centreline"])[: int(designated["index"]) + 1], out / "thread_3d.png")
    print(f"wrote {out / 'overlay.png'}, {out / 'thread_3d.png'} and {out / 'node.log'}")
    return 0


def replay_and_collect(bag: Path, timeout: float, node_proc: subprocess.Popen):
    """Replay ``bag`` and return the first (Path, grasp PoseStamped, debug Image or None)."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path as PathMsg
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image

    from ..ros.replay import replay

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    client = rclpy.create_node("suture_perception_demo", context=ctx)
    got: dict[str, list] = {"path": [], "grasp": [], "debug": []}
    client.create_subscription(PathMsg, "/suture_perception/thread_path", got["path"].append, 10)
    client.create_subscription(PoseStamped, "/suture_perception/grasp_pose", got["grasp"].append, 10)
    client.create_subscription(Image, "/suture_perception/debug_image", got["debug"].append, 2)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(client)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    deadline = time.monotonic() + timeout
    try:
        print("replaying the bag through the node ...", flush=True)
        replay(bag, node=client, wait_for_subscribers=1, wait_timeout=timeout)
        while time.monotonic() < deadline and not (got["path"] and got["grasp"] and got["debug"]):
            if node_proc.poll() is not None:
                raise InputError(f"the node exited with code {node_proc.returncode} (see node.log)")
            time.sleep(0.05)
        if not got["path"] or not got["grasp"]:
            raise NotFoundError(f"no thread_path from the node within {timeout:g} s (see node.log)")
        return got["path"][0], got["grasp"][0], (got["debug"][0] if got["debug"] else None)
    finally:
        executor.shutdown(timeout_sec=2.0)
        client.destroy_node()
        ctx.try_shutdown()
        spinner.join(timeout=2.0)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    return run_reporting("demo", lambda: run(args))


if __name__ == "__main__":
    sys.exit(main())
