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

"""The ament_python lint tests (REP 2004): ament_flake8 and ament_pep257 over the package, its tests,
benchmarks, scripts and launch file, with the project's settings from setup.cfg."""
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PATHS = [str(REPO / p) for p in ("suture_perception", "test", "benchmarks", "scripts", "launch", "setup.py")]
#: pep257 rules about docstring layout the project's prose docstrings do not follow
PEP257_IGNORE = ["D100", "D101", "D102", "D103", "D104", "D105", "D106", "D107", "D200", "D202", "D203", "D204",
                 "D205", "D209", "D210", "D212", "D213", "D400", "D401", "D402", "D403", "D404", "D405", "D406",
                 "D407", "D413", "D415"]


@pytest.mark.linter
def test_flake8():
    from ament_flake8.main import main_with_errors

    rc, errors = main_with_errors(argv=["--config", str(REPO / "setup.cfg"), *PATHS])
    assert rc == 0, f"{len(errors)} flake8 findings:\n" + "\n".join(errors)


@pytest.mark.linter
def test_pep257():
    from ament_pep257.main import main

    assert main(argv=["--ignore", *PEP257_IGNORE, "--", *PATHS]) == 0, "pep257 findings (printed above)"


@pytest.mark.linter
def test_copyright():
    """Every Python file carries the Apache-2.0 header (ament_copyright's check where it is installed:
    it is not on PyPI for this distribution, so the same rule is checked here too)."""
    files = [p for d in PATHS[:-1] for p in Path(d).rglob("*.py")] + [Path(PATHS[-1])]
    missing = [str(p.relative_to(REPO)) for p in files
               if "Copyright" not in p.read_text()[:300] or "Apache License, Version 2.0" not in p.read_text()[:1000]]
    assert not missing, f"no copyright / license header: {missing}"
    try:
        from ament_copyright.main import main
    except ImportError:
        return
    assert main(argv=PATHS) == 0
