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

"""``suture-perception`` command line: ``synth``, ``replay``, ``detect`` and ``console`` subcommands.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``run(args) -> int``. Exit codes: 0 success, 1 nothing found (detect), 2 bad input;
every error is one line on stderr.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from typing import Callable

from ..errors import InputError, NotFoundError

# subcommand -> (module implementing it, one-line help)
SUBCOMMANDS = {
    "synth": ("suture_perception.synth.cli", "generate synthetic stereo scenes (and bags) with ground truth"),
    "replay": ("suture_perception.ros.replay", "publish a rosbag2 bag with its recorded timing"),
    "detect": ("suture_perception.tools.detect_cli", "detect the thread in an image (pair) offline"),
    "console": ("suture_perception.ros.console", "operator console in the browser: live view, clicks, results"),
}


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line and exit code 2."""

    def error(self, message: str):  # noqa: D102
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The CLI parser; only ``command``'s module is imported (all of them when None).

    Importing lazily keeps ``detect`` free of rclpy start-up cost and keeps every other
    subcommand usable should one module fail to import.
    """
    parser = OneLineParser(prog="suture-perception", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if command is None or name == command:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), "")
    args = build_parser(command if command in SUBCOMMANDS else "").parse_args(argv)
    return run_reporting(f"suture-perception {args.command}",
                         lambda: importlib.import_module(args._module).run(args))


def run_reporting(prog: str, func: Callable[[], int | None]) -> int:
    """Run ``func`` and map the package's errors to one stderr line and an exit code."""
    try:
        return int(func() or 0)
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except NotFoundError as exc:
        print(f"{prog}: not found: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
