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

"""package.xml declares exactly what the package and its launch file import (rosdep keys)."""
import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent

#: import name -> rosdep key, where the two differ
ROSDEP_KEYS = {
    "numpy": "python3-numpy", "cv2": "python3-opencv", "yaml": "python3-yaml", "scipy": "python3-scipy",
    "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm", "rosbags": "python3-rosbags-pip",
}


def imported_top_level(files) -> set[str]:
    names = set()
    for path in files:
        for n in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(n, ast.Import):
                names |= {a.name.split(".")[0] for a in n.names}
            elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
                names.add(n.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != "suture_perception"}


def test_exec_depends_match_the_imports():
    files = [*(REPO / "suture_perception").rglob("*.py"), *(REPO / "launch").glob("*.py")]
    needed = {ROSDEP_KEYS.get(name, name) for name in imported_top_level(files)}
    declared = {e.text for e in ET.parse(REPO / "package.xml").getroot().iter("exec_depend")}
    assert needed - declared == set(), "imported but not declared in package.xml"
    assert declared - needed == set(), "declared in package.xml but never imported"
