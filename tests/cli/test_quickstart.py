"""The quickstart of the docs, run as written: every shell line after the set-up, then every
Python block, in one scratch folder, in order (a new user's first hour)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO, subprocess_env

PAGE = REPO / "docs" / "quickstart.md"
SETUP = ("make run", "source .venv/bin/activate")  # done by the test's own venv


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", PAGE.read_text(), flags=re.S)


def shell_lines() -> list[str]:
    lines = []
    for block in blocks("bash"):
        for line in block.splitlines():
            command = line.split("  #")[0].strip()
            if command and not command.startswith(SETUP):
                lines.append(command)
    return lines


def test_the_quickstart_has_what_it_promises():
    lines = shell_lines()
    assert any(line.startswith("bapp-run -m ") for line in lines)  # a sweep
    assert any(line.startswith("bapp-figures curves ") for line in lines)  # a plot of one's own sweep
    assert any("bapp.results import load" in b for b in blocks("python"))


@pytest.mark.slow
def test_the_quickstart_runs_as_written(tmp_path):
    env = subprocess_env()
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    for command in shell_lines():
        p = subprocess.run(command, shell=True, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
        assert p.returncode == 0, f"{command}\n{p.stderr[-2000:]}"
        assert "Traceback" not in p.stderr, command
    for code in blocks("python"):
        p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=300)
        assert p.returncode == 0, f"{code}\n{p.stderr[-2000:]}"
    assert (tmp_path / "curves.png").stat().st_size > 10_000
    assert any((tmp_path / "outputs" / "sweep-figures").iterdir())
