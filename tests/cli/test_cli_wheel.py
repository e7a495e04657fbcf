"""Packaging: conf/ ships in the wheel as bapp.conf and bapp-run works from anywhere after install."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _subpackages() -> set[str]:
    return {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "bapp").rglob("__init__.py")
            if "__pycache__" not in p.parts}


def test_pyproject_lists_every_package_and_maps_conf():
    tool = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(tool["packages"])
    assert _subpackages() | {"bapp.conf"} <= listed, "add the new subpackage to [tool.setuptools] packages"
    assert tool["package-dir"]["bapp.conf"] == "conf"
    assert (REPO / "conf" / "__init__.py").exists() and (REPO / "conf" / "config.yaml").exists()


@pytest.mark.slow
def test_installed_wheel_runs_from_any_directory(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(dist), str(REPO)],
                   check=True, cwd=tmp_path)
    wheel = next(dist.glob("bapp-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for yaml in (REPO / "conf").rglob("*.yaml"):
        assert f"bapp/conf/{yaml.relative_to(REPO / 'conf').as_posix()}" in names
    for pkg in _subpackages():
        assert f"{pkg.replace('.', '/')}/__init__.py" in names

    venv = tmp_path / "venv"  # a fresh venv: no system site-packages, nothing from the repo
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", str(wheel)], check=True, timeout=1200)

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "HYDRA_FULL_ERROR", "VIRTUAL_ENV")}
    where = subprocess.run([str(py), "-c", "import bapp, bapp.conf; print(bapp.__file__)"], cwd=elsewhere,
                           env=env, capture_output=True, text=True, check=True).stdout
    assert str(venv) in where and str(REPO) not in where
    for cmd in ([str(venv / "bin" / "bapp-run")], [str(py), "-m", "bapp.cli"]):
        p = subprocess.run([*cmd, "+experiment=smoke", "workers=1", "results_dir=res"], cwd=elsewhere, env=env,
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        assert "final entropy" in p.stdout
    assert list((elsewhere / "res").glob("*/part-*.parquet"))
    manifests = list((elsewhere / "res" / "_manifests").glob("*/manifest.json"))
    assert manifests and json.loads(manifests[0].read_text())["git_commit"] is None  # not a checkout
    bad = subprocess.run([str(venv / "bin" / "bapp-run"), "planner=foo"], cwd=elsewhere, env=env,
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "planner=foo" in bad.stderr
