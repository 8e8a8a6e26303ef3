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

"""Memory of the real node under a realistic stream: RSS over minutes with a new calibration every second.

    .venv/bin/python benchmarks/soak_memory.py --minutes 10 --calibration-every 1.0
        [--rate 15] [--click-every 5] [--warmup 60] [--max-growth 50] [--node-param NAME:=VALUE ...]
        [--node-env NAME=VALUE ...]
        [--json out.json] [--log /tmp/soak_memory.log]

Starts ``suture_perception_node`` as its own process (DDS kept on this machine by
``ros_env.apply()``) and publishes, for ``--minutes``, what a stereo camera and an operator send:
``--rate`` stereo pairs per second (the synthetic scene's 1536x1024 bgr8 images, stamped now)
with their CameraInfos, a new calibration (the baseline changed by 0.01 %) every
``--calibration-every`` seconds, and the scene's true clicks every ``--click-every`` seconds
(a detection each time; a Path stamped within ``--click-tolerance`` of the clicks answers them:
the node may answer from a neighbouring pair when DDS dropped the clicked one). The node's RSS
(and its private part, RssAnon, and the Fast DDS shared memory it touched, RssShmem) is sampled
every 0.25 s.

Prints RSS start (first sample) / after warm-up (the median of the last 5 s of the first
``--warmup`` seconds) / peak after the warm-up / end, the growth peak - after warm-up, the
largest RSS of each tenth of the run, the pairs and Paths, node CPU and /diagnostics by level;
progress goes to stderr. ``--node-param`` sets a ROS parameter of the node and ``--node-env`` an
environment variable of its process only (an allocator setting to compare, say). Exit code 0 when
the growth is at most ``--max-growth`` MiB, the node never crashed and every click pair got its
Path; else 3.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from fuzz_node import Client, NodeProcess, ValidScene, node_env, wait_for  # noqa: E402

from suture_perception.ros import ros_env  # noqa: E402


def stream(args, client: Client, node: NodeProcess, valid: ValidScene) -> dict:
    """Pairs at ``--rate``, a new calibration and the true clicks on their periods, for ``--minutes``."""
    t0 = time.monotonic()
    end = t0 + 60.0 * args.minutes
    frames, calibrations, clicks, k = 0, 0, [], 0
    infos = valid.infos
    next_calib = t0 + args.calibration_every if args.calibration_every > 0 else math.inf
    next_click = t0 + args.click_every if args.click_every > 0 else math.inf
    next_report = t0 + args.progress_every
    while time.monotonic() < end and node.alive():
        now = time.monotonic()
        if now >= next_calib:
            calibrations += 1
            infos = valid.calibration(calibrations)
            next_calib += args.calibration_every
        stamp = time.time_ns()
        valid.publish(client, stamp, infos)
        frames += 1
        if now >= next_click:
            valid.click(client, stamp)
            clicks.append(stamp)
            next_click += args.click_every
        if now >= next_report:
            progress(node, client, now - t0, frames, len(clicks))
            next_report += args.progress_every
        k += 1
        ahead = t0 + k / args.rate - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
    return {"frames": frames, "new_calibrations": calibrations, "clicks": clicks, "t0": t0,
            "end_t": time.monotonic(), "crashed": not node.alive()}


def progress(node: NodeProcess, client: Client, elapsed: float, frames: int, clicks: int) -> None:
    rss = node.rss[-1] if node.rss else (0.0, math.nan, math.nan, math.nan)
    print(f"[{elapsed:6.0f} s] RSS {rss[1]:.0f} MiB (RssAnon {rss[2]:.0f}, RssShmem {rss[3]:.0f}); "
          f"pairs sent {frames}, taken {client.values.get('pairs', '?')}; clicks {clicks}, "
          f"Paths {len(client.paths)}", file=sys.stderr, flush=True)


def figures(rss: list, column: int, t0: float, warm_end: float, end_t: float) -> dict:
    """start / after warm-up / peak after it / end, the growth, the peak of each tenth of the run."""
    warm_tail = [r[column] for r in rss if warm_end - 5.0 <= r[0] < warm_end]
    after = [r[column] for r in rss if warm_end <= r[0] <= end_t]
    base = statistics.median(warm_tail) if warm_tail else math.nan
    peak = max(after or [math.nan])
    span = (end_t - t0) / 10.0
    tenths = [max([r[column] for r in rss if t0 + i * span <= r[0] < t0 + (i + 1) * span] or [math.nan])
              for i in range(10)]
    return {"start": rss[0][column] if rss else math.nan, "after_warmup": base, "peak": peak,
            "end": after[-1] if after else math.nan, "growth": peak - base,
            "end_growth": (after[-1] - base) if after else math.nan, "tenths": tenths}


def report(args, run: dict, node: NodeProcess, client: Client) -> dict:
    warm_end = run["t0"] + args.warmup
    rss, anon, shm = (figures(node.rss, c, run["t0"], warm_end, run["end_t"]) for c in (1, 2, 3))
    stamps = sorted(client.paths)  # a click pair is answered from a pair within the click stamp tolerance
    answered = sum(1 for s in run["clicks"] if any(abs(p - s) <= args.click_tolerance * 1e9 for p in stamps))
    values = client.values
    result = {"minutes": args.minutes, "rate": args.rate, "calibration_every": args.calibration_every,
              "frames_sent": run["frames"], "new_calibrations": run["new_calibrations"],
              "node_pairs": int(values.get("pairs") or 0), "node_detections": int(values.get("detections") or 0),
              "click_pairs": len(run["clicks"]), "paths": answered, "crashed": run["crashed"],
              "node_cpu_s": round(node.cpu_at_stop, 1), "rss_mib": rss, "rss_anon_mib": anon,
              "rss_shmem_mib": shm, "diagnostics_by_level": dict(client.levels), "node_env": args.node_env,
              "node_params": args.node_param}

    def line(f: dict) -> str:
        return (f"{f['start']:.0f} / {f['after_warmup']:.0f} / {f['peak']:.0f} / {f['end']:.0f}; "
                f"{f['growth']:+.0f} (end {f['end_growth']:+.0f})")
    rows = [("stereo pairs sent / taken by the node", f"{run['frames']} / {result['node_pairs']}"),
            ("new calibrations", run["new_calibrations"]),
            ("click pairs / Paths for them / detections", f"{len(run['clicks'])} / {answered} / "
                                                          f"{result['node_detections']}"),
            ("node crashed", run["crashed"]), ("node CPU (s)", result["node_cpu_s"]),
            ("RSS MiB: start / after warm-up / peak after / end; growth", line(rss)),
            ("of which private (RssAnon)", line(anon)), ("of which DDS shared memory (RssShmem)", line(shm)),
            ("RSS MiB, peak of each tenth of the run", " ".join(f"{v:.0f}" for v in rss["tenths"])),
            ("/diagnostics statuses by level", ", ".join(f"{k} {v}" for k, v in sorted(client.levels.items()))),
            ("WARN and ERROR statuses", "; ".join(f"{lvl} {n} {text}" for (lvl, text), n
                                                  in client.messages.most_common() if lvl != "OK") or "none")]
    env = " ".join(args.node_env + args.node_param)
    print(f"\n| soak_memory.py --minutes {args.minutes:g} --rate {args.rate:g} --calibration-every "
          f"{args.calibration_every:g}{' (node ' + env + ')' if env else ''} | value |\n|---|---|")
    for name, value in rows:
        print(f"| {name} | {value} |")
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=15.0, help="stereo pairs per second")
    ap.add_argument("--calibration-every", type=float, default=1.0, help="s between new calibrations (0: none)")
    ap.add_argument("--click-every", type=float, default=5.0, help="s between click pairs (0: none)")
    ap.add_argument("--click-tolerance", type=float, default=0.5,
                    help="s between a click's stamp and its Path's (the node's node.click_stamp_tolerance)")
    ap.add_argument("--warmup", type=float, default=60.0, help="s before the 'after warm-up' RSS")
    ap.add_argument("--max-growth", type=float, default=50.0, help="MiB of RSS growth allowed after the warm-up")
    ap.add_argument("--progress-every", type=float, default=30.0, help="s between progress lines on stderr")
    ap.add_argument("--node-env", action="append", default=[], metavar="NAME=VALUE",
                    help="environment variable for the node's process only (repeatable)")
    ap.add_argument("--node-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="ROS parameter of the node (repeatable), e.g. node.malloc_mmap_threshold:=0")
    ap.add_argument("--scenario", default="1x")
    ap.add_argument("--scene-seed", type=int, default=1)
    ap.add_argument("--json", type=Path, help="write the figures here")
    ap.add_argument("--log", type=Path, default=Path("/tmp/soak_memory.log"), help="the node's log")
    args = ap.parse_args()
    args.warmup = min(args.warmup, 30.0 * args.minutes)  # at most half the run

    env = ros_env.apply()
    from suture_perception.synth import generate_scene

    valid = ValidScene(generate_scene(args.scenario, args.scene_seed))
    args.log.write_text("")
    node = NodeProcess(node_env(env, args.node_env), args.log, tuple(args.node_param))
    client = Client()
    try:
        if not wait_for(client.matched, 60.0) or not node.alive():
            print(f"the node did not come up; see {args.log}", file=sys.stderr)
            return 1
        run = stream(args, client, node, valid)
        wait_for(lambda: len(client.paths) >= len(run["clicks"]), 30.0)  # the last click's Path
        time.sleep(1.0)  # the last /diagnostics and RSS samples
    finally:
        node.stop()
        client.close()
        ros_env.remove_stale_shm(min_age_s=0.0)
    result = report(args, run, node, client)
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, default=float))
    ok = not run["crashed"] and result["paths"] == result["click_pairs"]
    return 0 if ok and result["rss_mib"]["growth"] <= args.max_growth else 3


if __name__ == "__main__":
    sys.exit(main())
