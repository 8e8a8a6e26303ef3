#!/usr/bin/env python3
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

"""Print the longest modules and functions of the package (lines), outside synth/ and the tests.

    python scripts/code_size.py [--top 10] [--root suture_perception]

Modules by their line count; functions and methods (nested ones too, named ``outer.inner``) by the lines from
their first decorator or ``def`` to their last line (``ast``).
"""
from __future__ import annotations

import argparse
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def modules(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*.py") if "synth" not in p.relative_to(root).parts)


def functions(tree: ast.AST, prefix: str = ""):
    """(qualified name, lines) of every function under ``tree``."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            yield prefix + node.name, node.end_lineno - first + 1
            yield from functions(node, prefix + node.name + ".")
        elif isinstance(node, ast.ClassDef):
            yield from functions(node, prefix + node.name + ".")
        else:
            yield from functions(node, prefix)


def module_sizes(root: Path) -> list[tuple[int, Path]]:
    """(lines, path relative to ``root``'s parent) of every module under ``root`` outside synth/, longest first."""
    return sorted(((len(p.read_text(encoding="utf-8").splitlines()), p.relative_to(root.parent))
                   for p in modules(root)), reverse=True)


def function_sizes(root: Path) -> list[tuple[int, str]]:
    """(lines, ``module:qualified.name``) of every function under ``root`` outside synth/, longest first."""
    return sorted(((n, f"{p.relative_to(root.parent)}:{name}") for p in modules(root)
                   for name, n in functions(ast.parse(p.read_text(encoding="utf-8")))), reverse=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=10, help="how many of each (default 10)")
    ap.add_argument("--root", type=Path, default=REPO / "suture_perception", help="package folder")
    args = ap.parse_args(argv)
    sizes, funcs = module_sizes(args.root), function_sizes(args.root)
    print("| module | lines |\n|---|---|")
    for n, p in sizes[: args.top]:
        print(f"| `{p}` | {n} |")
    print("\n| function | lines |\n|---|---|")
    for n, name in funcs[: args.top]:
        print(f"| `{name}` | {n} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
