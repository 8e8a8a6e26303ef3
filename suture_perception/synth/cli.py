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

"""``suture-perception synth``: render synthetic scenes (and optional rosbag2 recordings).

Scenes go to ``OUT/<scenario>_<seed>/`` (``left.png``, ``right.png``, ``left.yaml``,
``right.yaml``, ``truth.json``). With ``--bag``, each scene becomes a sequence of
``--frames`` stereo pairs at ``--rate`` Hz (``--motion move|drop``) written with
``bag_write.write_stereo_bag``; the two operator clicks (tip, then grasp) are recorded shortly
after the second frame (the first one if there is only one), stamped with that frame's
stamp. The scene folder then holds the clicked frame and ``sequence.json`` (per-frame stamp
and truth). ``--motion tracking`` / ``tracking_short`` write the motion sequences of
``synth.motion.generate_motion`` (15 Hz, their own length; ``--frames`` is not used) clicked on
the first frame, with each frame's phase and event in ``sequence.json``.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..errors import InputError
from .scenarios import SCENARIOS

START_NS = 1_700_000_000_000_000_000  # first frame stamp of generated bags


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", required=True,
                        help=f"scenario name or 'all' ({', '.join(SCENARIOS)})")
    parser.add_argument("--count", type=int, default=1, help="scenes per scenario (seeds S..S+N-1)")
    parser.add_argument("--seed", type=int, default=0, help="first seed (non-negative)")
    parser.add_argument("--out", help="folder for the scene folders")
    parser.add_argument("--bag", help="write a rosbag2 recording per scene: the bag path (one scene) "
                                      "or a folder of bags <scenario>_<seed> (several)")
    parser.add_argument("--frames", type=int, default=30, help="frames per bag")
    parser.add_argument("--rate", type=float, default=15.0, help="frame rate of the bag (Hz)")
    parser.add_argument("--motion", choices=("move", "drop", "tracking", "tracking_short"), default="move",
                        help="move: thread dragged smoothly; drop: sudden shape change near the tip; tracking "
                             "(_short): slide, lift and swing, drops, occlusion (synth.motion)")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage plugin")


def _writable_dir(path: str, what: str) -> Path:
    d = Path(path)
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / ".synth_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise InputError(f"{what} folder {d} is not writable: {exc.strerror or exc}") from None
    return d


def _jobs(args: argparse.Namespace) -> list[tuple[str, int]]:
    if args.scenario != "all" and args.scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {args.scenario!r} (choose from all, {', '.join(SCENARIOS)})")
    if args.count < 1:
        raise InputError(f"--count must be >= 1, got {args.count}")
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    names = list(SCENARIOS) if args.scenario == "all" else [args.scenario]
    return [(name, args.seed + i) for name in names for i in range(args.count)]


def write_scenes_bag(path: Path, scenes: list, rate: float, storage: str = "mcap", k: int | None = None,
                     t0_ns: int = START_NS) -> int:
    """``scenes`` as a rosbag2 recording, one pair per 1/``rate`` s from ``t0_ns``, the clicks of scene
    ``k`` (default: the second, the first if there is one) on it; returns ``k``."""
    from ..ros.bag_write import Click, StereoFrame, write_stereo_bag

    period = int(round(1e9 / rate))
    stamps = [t0_ns + k * period for k in range(len(scenes))]
    k = (1 if len(scenes) > 1 else 0) if k is None else k
    clicks = [Click(stamps[k] + int(frac * period), stamps[k], *scenes[k].truth["clicks"][name])
              for frac, name in ((0.2, "tip"), (0.6, "grasp"))]
    frames = (StereoFrame(stamp, s.left, s.right, s.calib.left, s.calib.right) for stamp, s in zip(stamps, scenes))
    write_stereo_bag(path, frames, clicks, storage=storage)
    return k


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .motion import RATE_HZ, generate_motion
    from .scene import generate_scene, generate_sequence

    jobs = _jobs(args)
    if args.out is None and args.bag is None:
        raise InputError("give --out (scene folders) and/or --bag (recordings)")
    out = _writable_dir(args.out, "output") if args.out else None
    bag_dir = None
    if args.bag:
        if args.frames < 1:
            raise InputError(f"--frames must be >= 1, got {args.frames}")
        if not args.rate > 0:
            raise InputError(f"--rate must be > 0, got {args.rate}")
        if len(jobs) > 1:
            bag_dir = _writable_dir(args.bag, "bag")
        else:
            _writable_dir(str(Path(args.bag).resolve().parent), "bag")
    for name, seed in tqdm(jobs, desc="synth", unit="scene"):
        if not args.bag:
            generate_scene(name, seed).save(out / f"{name}_{seed}")
            continue
        phases = None
        if args.motion.startswith("tracking"):
            motion = generate_motion(name, seed, short=args.motion == "tracking_short")
            scenes, phases = [f.scene for f in motion], [(f.phase, f.event) for f in motion]
        else:
            scenes = generate_sequence(name, seed, args.frames, args.motion)
        path = bag_dir / f"{name}_{seed}" if bag_dir is not None else Path(args.bag)
        rate = RATE_HZ if phases else args.rate
        k = write_scenes_bag(path, scenes, rate, args.storage, 0 if phases else None)
        if out is not None:
            folder = scenes[k].save(out / f"{name}_{seed}")
            period = 1e9 / rate
            seq = [{"stamp_ns": START_NS + int(round(period)) * i, "truth": s.truth} for i, s in enumerate(scenes)]
            for item, (phase, event) in zip(seq, phases or ()):
                item.update(phase=phase, event=event)
            with open(folder / "sequence.json", "w", encoding="utf-8") as fh:
                json.dump({"clicked_frame": k, "motion": args.motion, "frames": seq}, fh)
    where = ", ".join(str(p) for p in (out, bag_dir or (args.bag and Path(args.bag))) if p)
    print(f"synth: {len(jobs)} scene(s) written to {where}")
    return 0
