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

"""The user documentation: the parameter reference is current, README and docs/ stay short, inside the
repository and free of words about how they were made, and the license matches package.xml."""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from repo_scripts import load_script

REPO = Path(__file__).resolve().parent.parent
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
# words about the making of the documents, not about the package
FORBIDDEN = [r"\bsessions?\b", r"\bthrowaway\b", r"\bthis VM\b", r"\.\./shared", r"\bsandbox\b",
             r"(?<![/\w])helpers?\b(?!/)", r"\bwork period\b"]
# a commit named with a hash is allowed only as a table's 'commit' field in docs/benchmarks.md
HASH = re.compile(r"(?<![\w/.-])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}(?![\w/.-])")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _generator():
    return load_script("gen_param_docs")


def test_parameter_reference_is_current():
    gen = _generator()
    text = gen.render()
    assert (REPO / "docs" / "parameters.md").read_text(encoding="utf-8") == text, \
        "docs/parameters.md is stale: run `make docs` (python scripts/gen_param_docs.py) and commit it"


def test_parameter_reference_lists_every_parameter_with_its_default():
    from suture_perception.params import CONSOLE_SCHEMA, SCHEMA, load_console_params, load_params

    text = (REPO / "docs" / "parameters.md").read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| `([a-z_0-9]+\.[a-z_0-9]+)` \| \w+ \| `([^`]*)` \|", text, re.MULTILINE))
    flat = load_params().flat()
    flat.update({f"console.{k}": v for k, v in load_console_params().items()})
    assert set(rows) == {f"{s}.{n}" for s, names in {**SCHEMA, **CONSOLE_SCHEMA}.items() for n in names}
    for key, shown in rows.items():
        value = flat[key]
        want = ("true" if value else "false") if isinstance(value, bool) else ('""' if value == "" else str(value))
        assert shown == want, key


def test_readme_is_short():
    assert (REPO / "README.md").stat().st_size < 12 * 1024


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_no_words_about_the_making(doc):
    text = doc.read_text(encoding="utf-8")
    for pattern in FORBIDDEN:
        hits = [m.group(0) for m in re.finditer(pattern, text, re.IGNORECASE)]
        assert not hits, f"{doc.name}: {pattern!r} found: {hits[:3]}"
    for line in text.splitlines():
        for m in HASH.finditer(line):
            allowed = doc.name == "benchmarks.md" and re.search(rf"\bcommit {m.group(0)}\b", line)
            assert allowed, f"{doc.name}: commit hash {m.group(0)} outside a benchmark's commit field: {line}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_links_stay_inside_the_repository_and_exist(doc):
    for target in LINK.findall(doc.read_text(encoding="utf-8")):
        if target.startswith("#"):
            continue
        assert "://" not in target, f"{doc.name}: link outside the repository: {target}"
        path = (doc.parent / target.split("#")[0]).resolve()
        assert path.is_relative_to(REPO) and path.exists(), f"{doc.name}: broken link {target}"


def test_license_and_version_match_the_package_manifest():
    manifest = ET.parse(REPO / "package.xml").getroot()
    assert manifest.findtext("license") == "Apache-2.0"
    license_text = (REPO / "LICENSE").read_text(encoding="utf-8")
    assert "Apache License" in license_text and "Version 2.0, January 2004" in license_text
    assert "END OF TERMS AND CONDITIONS" in license_text  # the full text, not a pointer to it
    version = manifest.findtext("version")
    assert re.search(rf'version="{re.escape(version)}"', (REPO / "setup.py").read_text())
    changelog = (REPO / "CHANGELOG.rst").read_text(encoding="utf-8")
    assert re.search(rf"^{re.escape(version)} \(\d{{4}}-\d\d-\d\d\)$", changelog, re.MULTILINE), \
        f"CHANGELOG.rst has no entry for version {version}"
