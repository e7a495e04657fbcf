"""The tested environment is reproducible (issue 21, item 8).

Facts tested: constraints.txt pins, with ==, every dependency bapp declares (its extras
included) at a version its requirement allows; make test, make test-cluster and the tune
venv install through it, CI runs those targets, and a target tests the newest releases;
the property tests run under the derandomised profile unless the exploratory one is asked
for; when this venv was installed by `make test`, what is installed is what is pinned.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

REPO = Path(__file__).resolve().parents[2]
CONSTRAINTS = REPO / "constraints.txt"


def _pins() -> dict[str, str]:
    pins = {}
    for line in CONSTRAINTS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep and version, f"constraints.txt: {line!r} is not pinned with =="
            pins[canonicalize_name(name)] = version
    return pins


def _declared() -> list[Requirement]:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    reqs = [*project["dependencies"], *(r for extra in project["optional-dependencies"].values() for r in extra)]
    return [Requirement(r) for r in reqs]


def test_every_declared_dependency_is_pinned_at_an_allowed_version():
    pins = _pins()
    assert "bapp" not in pins
    for req in _declared():
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} (pyproject.toml) is not in constraints.txt; run `make constraints`"
        assert req.specifier.contains(pins[name], prereleases=True), (req, pins[name])


def test_make_and_ci_install_through_the_constraints():
    make = (REPO / "Makefile").read_text()
    assert re.search(r"^CONSTRAINTS := constraints.txt$", make, re.M)
    installs = [x for x in make.splitlines() if "pip install" in x and "-e '." in x]
    pinned = [x for x in installs if "-c $(CONSTRAINTS)" in x]
    unpinned = [x for x in installs if x not in pinned]
    # the stamp of make test, the cluster extras, the training extra (make test-rl), the tune venv
    # and the docs venv are pinned; only the two targets that exist to take the newest releases are not
    assert len(pinned) == 5, installs
    assert all(".venv-latest" in x or ".venv-constraints" in x for x in unpinned), unpinned
    assert re.search(r"^test-latest:", make, re.M) and re.search(r"^test-explore:", make, re.M)
    assert re.search(r"^\$\(STAMP\): pyproject.toml \$\(CONSTRAINTS\)$", make, re.M)  # new pins reinstall
    ci = (REPO / ".ci" / "run").read_text()
    assert "make test\n" in ci and "make test-cluster" in ci and "make test-rl" in ci


def test_the_property_tests_are_derandomised_unless_asked_to_explore():
    from hypothesis import settings

    if os.environ.get("BAPP_HYPOTHESIS_PROFILE", "ci") == "ci":
        assert settings.default.derandomize is True and settings.default.database is None
    code = ("import sys; sys.path.insert(0, 'tests'); import conftest; from hypothesis import settings; "
            "print(settings.default.derandomize)")
    for profile, expected in (("ci", "True"), ("explore", "False")):
        out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120,
                             env={**os.environ, "BAPP_HYPOTHESIS_PROFILE": profile})
        assert out.stdout.strip() == expected, out.stderr


@pytest.mark.skipif(not (Path(sys.prefix) / ".installed").exists(), reason="this venv was not made by `make test`")
def test_the_venv_of_make_test_holds_the_pinned_versions():
    pins = _pins()
    wrong = []
    for dist in metadata.distributions():
        name = canonicalize_name(dist.metadata["Name"])
        if name in pins and dist.version != pins[name]:
            wrong.append(f"{name} {dist.version} != {pins[name]}")
    assert not wrong, wrong
