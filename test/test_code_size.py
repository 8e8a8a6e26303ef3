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

"""Size limits of the package outside synth/ (issue #17), measured as ``scripts/code_size.py`` does: a
module at most ``MAX_MODULE_LINES`` lines, a function or method (nested ones too) at most
``MAX_FUNCTION_LINES`` from its first decorator or ``def`` to its last line. ``ALLOWED`` names the few
modules still over their limit; an entry must go once its module is back under it."""
from __future__ import annotations

import ast
import textwrap
from pathlib import Path

from repo_scripts import load_script

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "suture_perception"
MAX_MODULE_LINES = 420
MAX_FUNCTION_LINES = 60
# module -> why it may be longer for now
ALLOWED: dict[str, str] = {}


def _code_size():
    return load_script("code_size")


def test_modules_within_limit():
    over = [f"{p} ({n} lines)" for n, p in _code_size().module_sizes(PACKAGE)
            if n > MAX_MODULE_LINES and p.as_posix() not in ALLOWED]
    assert not over, f"modules over {MAX_MODULE_LINES} lines (split them by concern): {', '.join(over)}"


def test_allowed_modules_are_still_over_the_limit():
    sizes = {p.as_posix(): n for n, p in _code_size().module_sizes(PACKAGE)}
    stale = [m for m in ALLOWED if sizes.get(m, 0) <= MAX_MODULE_LINES]
    assert not stale, f"remove from ALLOWED (gone or within {MAX_MODULE_LINES} lines): {', '.join(stale)}"


def test_functions_within_limit():
    over = [f"{name} ({n} lines)" for n, name in _code_size().function_sizes(PACKAGE) if n > MAX_FUNCTION_LINES]
    assert not over, f"functions over {MAX_FUNCTION_LINES} lines (extract named steps): {', '.join(over)}"


def test_measure_finds_long_functions_methods_and_nested_ones():
    body = "".join(f"    x{i} = {i}\n" for i in range(68))
    source = (f"@decorator\ndef long():\n{body}\n"
              f"class A:\n    def method(self):\n{textwrap.indent(body, '    ')}\n"
              f"def outer():\n    def inner():\n{textwrap.indent(body, '    ')}    return inner\n")
    sizes = dict(_code_size().functions(ast.parse(source)))
    assert sizes["long"] == 70  # decorator, def and 68 lines
    assert sizes["A.method"] == 69
    assert sizes["outer.inner"] == 69 and sizes["outer"] == 71
    assert all(n > MAX_FUNCTION_LINES for n in sizes.values())


def test_measure_skips_synth_only(tmp_path):
    for rel in ("pkg/a.py", "pkg/synth/scene.py", "pkg/sub/b.py"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("def f():\n    return 1\n", encoding="utf-8")
    sizes = _code_size().module_sizes(tmp_path / "pkg")
    assert sorted(p.as_posix() for _, p in sizes) == ["pkg/a.py", "pkg/sub/b.py"]
    assert [n for n, _ in _code_size().function_sizes(tmp_path / "pkg")] == [2, 2]
