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
