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

"""Speed and content of the synthetic scene generator, per scenario (Markdown table).

    .venv/bin/python benchmarks/bench_synth.py --count 5 [--scenarios 1x 2x ...]

Wall and CPU time per scene (``generate_scene``: rig, texture, both views, truth), mean
projected thread width, mean tip-to-grasp length, share of scenes with lifted sections.
"""
from __future__ import annotations

import argparse
import statistics
import time

from tqdm import tqdm

from suture_perception.synth import SCENARIOS, generate_scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=5, help="scenes per scenario")
    ap.add_argument("--seed", type=int, default=1000, help="first seed")
    ap.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    args = ap.parse_args()
    jobs = [(name, args.seed + i) for name in args.scenarios for i in range(args.count)]
    stats: dict[str, list] = {name: [] for name in args.scenarios}
    for name, seed in tqdm(jobs, desc="scenes", unit="scene"):
        w, c = time.perf_counter(), time.process_time()
        scene = generate_scene(name, seed)
        stats[name].append((time.perf_counter() - w, time.process_time() - c, scene.truth))
    print("| scenario | scenes | wall s/scene (median / max) | CPU s/scene (median) | thread width px | "
          "tip-grasp mm | lifted |")
    print("|---|---|---|---|---|---|---|")
    for name, entries in stats.items():
        wall = [e[0] for e in entries]
        cpu = [e[1] for e in entries]
        truths = [e[2] for e in entries]
        print(f"| {name} | {len(entries)} | {statistics.median(wall):.2f} / {max(wall):.2f} | "
              f"{statistics.median(cpu):.2f} | {statistics.mean(t['thread_width_px'] for t in truths):.2f} | "
              f"{statistics.mean(t['length_tip_to_grasp'] for t in truths) * 1e3:.1f} | "
              f"{sum(bool(t['lifted_sections']) for t in truths)}/{len(truths)} |")
    allw = [e[0] for v in stats.values() for e in v]
    print(f"\nall: {len(allw)} scenes, median {statistics.median(allw):.2f} s, mean {statistics.mean(allw):.2f} s wall")


if __name__ == "__main__":
    main()
