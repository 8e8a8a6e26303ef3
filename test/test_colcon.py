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

"""``colcon build`` of a copy of the package into a temporary workspace, then the install tree.

colcon-core, colcon-ros and ament_package come from the venv; nothing else is needed
(no sourced ROS, no AMENT_PREFIX_PATH). The source is copied first so the build's
``build/``, ``install/``, ``log/`` and egg-info never land in the work tree. The console
script is run after sourcing the generated ``install/setup.sh``, and the package must
then import from the install tree (not from the editable source checkout).
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from waiting import DEADLINE_S

ROOT = Path(__file__).resolve().parent.parent
PKG = "suture_perception"
IGNORE = shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "*.egg-info", "__pycache__",
                                ".pytest_cache", "demo_out", "*.pyc")
EXPECTED = [
    f"lib/{PKG}/suture-perception",
    f"lib/{PKG}/suture_perception_node",
    f"lib/{PKG}/suture_perception_console",
    f"share/{PKG}/package.xml",
    f"share/{PKG}/config/params.yaml",
    f"share/{PKG}/config/fastdds_shm.xml",
    f"share/ament_index/resource_index/packages/{PKG}",
]


def _in_install(install: Path, code: str) -> subprocess.CompletedProcess:
    """Run ``sh -c`` with ``install/setup.sh`` sourced, from a neutral directory."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    return subprocess.run(["sh", "-c", f". '{install}/setup.sh' && {code}"], cwd="/", env=env,
                          capture_output=True, text=True, timeout=DEADLINE_S)


def test_colcon_build_install_tree(tmp_path):
    src = tmp_path / "src" / PKG
    shutil.copytree(ROOT, src, ignore=IGNORE)
    install = tmp_path / "install"
    env = dict(os.environ, COLCON_HOME=str(tmp_path / "colcon_home"))
    env.pop("PYTHONPATH", None)
    build = subprocess.run(
        [sys.executable, "-m", "colcon", "--log-base", str(tmp_path / "log"), "build", "--merge-install",
         "--base-paths", str(tmp_path / "src"), "--build-base", str(tmp_path / "build"),
         "--install-base", str(install)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=DEADLINE_S)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    assert f"Finished <<< {PKG}" in build.stdout, build.stdout[-1000:]

    missing = [p for p in EXPECTED if not (install / p).is_file()]
    assert not missing, f"missing from the install tree: {missing}"
    for script in EXPECTED[:3]:
        assert os.access(install / script, os.X_OK), f"{script} is not executable"

    site = install / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    probe = _in_install(install, f"'{sys.executable}' -c 'import {PKG}, {PKG}.ros.ros_env as r; "
                                 f"print({PKG}.__file__); print(r.local_dds_env()[\"FASTDDS_DEFAULT_PROFILES_FILE\"])'")
    assert probe.returncode == 0, probe.stderr[-2000:]
    module_file, profile = probe.stdout.split()
    assert Path(module_file).is_relative_to(site), f"imported from {module_file}, not the install"
    assert Path(profile) == install / "share" / PKG / "config" / "fastdds_shm.xml"
    assert (site / PKG / "tools" / "console_page.html").is_file()  # the console's page (package_data)

    help_run = _in_install(install, f"'{install}/lib/{PKG}/suture-perception' --help")
    assert help_run.returncode == 0, help_run.stderr[-2000:]
    for sub in ("synth", "replay", "detect", "console"):
        assert sub in help_run.stdout
