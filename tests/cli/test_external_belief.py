"""A belief model from a package outside bapp: docs/extending.md's example, copied out of the
page, declared in the entry-point group ``bapp.beliefs`` and selected with
``bapp-run belief.model=<name>`` or tracked with ``belief.track=<name>``. Adding it touches no
file of ``bapp/``; a broken one breaks only the runs that select it.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from bapp.model import beliefs
from bapp import results
from bapp.model.config import ConfigError
from bapp.model.mission import simulate
from configs import mission_config
from conftest import REPO, subprocess_env, tree_digest

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")


def _doc_example() -> str:
    """The first Python block of docs/extending.md's section on belief models."""
    text = (REPO / "docs" / "extending.md").read_text()
    section = text.split("## A new belief model", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def _site(tmp_path: Path, entry: str, module: str = "") -> Path:
    site = tmp_path / "site"
    (site / "mybelief").mkdir(parents=True)
    (site / "mybelief" / "__init__.py").write_text(module or _doc_example())
    info = site / "mybelief-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mybelief\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[bapp.beliefs]\n{entry}\n")
    return site


def _run(args, tmp_path, site):
    env = subprocess_env()
    env["PYTHONPATH"] = f"{site}:{env['PYTHONPATH']}"
    return subprocess.run([BAPP_RUN, *args], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


SMALL = ["trials=2", "rounds=6", "workers=1", "runner.progress=false"]


@pytest.mark.slow  # make test's 5-minute budget; CI runs it in make test-slow
def test_the_documented_model_runs_through_bapp_run(tmp_path):
    before = tree_digest(REPO / "bapp")
    site = _site(tmp_path, "stubborn = mybelief:Stubborn")
    p = _run(["belief.model=stubborn", "results_dir=own", *SMALL], tmp_path, site)
    assert p.returncode == 0, p.stderr
    own = results.load(tmp_path / "own")
    assert set(own["entropy"]) == {1.0}  # it never learns: the map keeps its initial entropy
    assert own.groupby("trial")["brier"].nunique().eq(1).all()
    assert (own["stubborn_ignored"] == own["round"]).all()  # one robot a round, every path ignored
    p = _run(["belief.track=stubborn", "results_dir=tracked", *SMALL], tmp_path, site)
    assert p.returncode == 0, p.stderr
    p = _run(["results_dir=plain", *SMALL], tmp_path, site)
    assert p.returncode == 0, p.stderr
    tracked, plain = results.load(tmp_path / "tracked"), results.load(tmp_path / "plain")
    assert set(tracked["entropy_stubborn"]) == {1.0} and tracked["mf_gap"].max() > 0
    cols = ["trial", "round", "robot", "failed", "entropy", "robots_lost", "brier", "logloss"]
    assert tracked[cols].equals(plain[cols])  # tracking changes no decision
    assert [list(c) for c in tracked["path_cells"]] == [list(c) for c in plain["path_cells"]]
    assert tree_digest(REPO / "bapp") == before


def test_a_broken_model_breaks_only_the_runs_that_select_it(tmp_path):
    site = _site(tmp_path, "broken = mybelief:Stubborn", module="import no_such_module_anywhere\n")
    p = _run(["belief.model=broken", "results_dir=res", *SMALL], tmp_path, site)
    assert p.returncode == 2
    line = p.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert ("belief.model=broken: entry point broken = mybelief:Stubborn of group bapp.beliefs: cannot be "
            "imported (ModuleNotFoundError: No module named 'no_such_module_anywhere')") in line
    p = _run(["results_dir=res", *SMALL], tmp_path, site)
    assert p.returncode == 0, p.stderr


def test_entry_points_load_lazily_and_only_belief_models(tmp_path, monkeypatch):
    site = _site(tmp_path, "stubborn = mybelief:Stubborn\nnot_a_model = mybelief:np")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(beliefs, "_LOADED", {})
    assert {"stubborn", "not_a_model"} <= set(beliefs.belief_names())
    assert "mybelief" not in sys.modules  # listing names imports nothing
    with pytest.raises(ConfigError, match=r"belief.model=not_a_model: entry point not_a_model = mybelief:np of "
                                          r"group bapp.beliefs: <module 'numpy'.* is not a subclass of"):
        mission_config({}, belief={"model": "not_a_model"})
    rows = simulate(mission_config({"rounds": 3, "grid": {"rows": 5, "cols": 5}}, belief={"model": "stubborn"}), 0, 0)
    assert [r["stubborn_ignored"] for r in rows] == [1.0, 2.0, 3.0]
    assert rows[0]["entropy"] == 1.0
    monkeypatch.delitem(sys.modules, "mybelief")
