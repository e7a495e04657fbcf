"""A planner from a package outside bapp: registered through the entry-point group
``bapp.planners``, chosen with ``bapp-run planner=<name>`` from a planner YAML on
``hydra.searchpath``; it runs in a sweep, is read back by ``bapp.results.load`` and is drawn
in Fig. 3 with the colour and label it declared. Adding it touches no file of ``bapp/``.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from bapp import results
from conftest import REPO, subprocess_env

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")

PACKAGE = '''
"""greedy: beam search with a beam of `width` paths (1 = greedy), a planner outside bapp."""
from dataclasses import dataclass

from bapp.config import ConfigError, PlannerConfig
from bapp.planners import Plan, Planner, shannon_tables
from bapp.registry import register_planner


@dataclass
class GreedyConfig(PlannerConfig):
    name: str = "greedy"
    width: int = 1  # partial paths kept per step

    def validate(self, prefix="planner"):
        super().validate(prefix)
        if not isinstance(self.width, int) or isinstance(self.width, bool) or self.width < 1:
            raise ConfigError(f"{prefix}.width={self.width!r}: must be an integer >= 1")
        return self


@register_planner(name="greedy", config=GreedyConfig, label="Greedy (width 1)", color="#8c564b", abbrev="G")
class GreedyPlanner(Planner):
    def plan(self, req):
        from bapp.search import beam_search

        cells, score = beam_search(req.grid, shannon_tables(req), req.base, req.allowed, req.path_length,
                                   self.cfg.width, self.rng, req.allow_revisit)
        return Plan(cells, 1.0, float(score), 1)


def not_a_planner(cfg, rng):
    return None
'''

PLANNER_YAML = """\
# greedy, from the package mypkg (entry point bapp.planners: greedy = mypkg:GreedyPlanner)
defaults:
  - greedy_schema
  - _self_
"""

FIGURE = textwrap.dedent("""
    import sys
    from bapp import results
    from bapp.figures import fig3
    df = results.load(sys.argv[1])
    fig = fig3.build_fig3(df)
    line = next(l for l in fig.axes[0].get_lines() if l.get_label().startswith("Greedy"))
    print(line.get_label(), line.get_color())
""")


def _external(tmp_path: Path, target: str = "mypkg:GreedyPlanner") -> tuple[Path, Path]:
    site = tmp_path / "site"
    (site / "mypkg").mkdir(parents=True)
    (site / "mypkg" / "__init__.py").write_text(PACKAGE)
    info = site / "mypkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mypkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[bapp.planners]\ngreedy = {target}\n")
    conf = tmp_path / "conf" / "planner"
    conf.mkdir(parents=True)
    (conf / "greedy.yaml").write_text(PLANNER_YAML)
    return site, conf.parent


def _digest(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode() + p.read_bytes())
    return h.hexdigest()


def _run(args, tmp_path, site):
    env = subprocess_env()
    env["PYTHONPATH"] = f"{site}:{env['PYTHONPATH']}"
    return subprocess.run([BAPP_RUN, *args], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_a_planner_of_another_package_runs_sweeps_loads_and_draws(tmp_path):
    before = _digest(REPO / "bapp")
    site, conf = _external(tmp_path)
    small = ["trials=2", "rounds=3", "workers=1", "runner.progress=false", f"hydra.searchpath=[file://{conf}]"]
    p = _run(["-m", "+experiment=fig3", "planner=random,std_itp,sig,tid,greedy", "planner.width=2", "results_dir=res",
              *small], tmp_path, site)
    # planner.width is greedy's own key: the four others refuse it, naming it
    assert p.returncode == 2 and "planner.width=2: unknown key for planner random; allowed: name" in p.stderr
    p = _run(["-m", "+experiment=fig3", "planner=random,std_itp,sig,tid,greedy", "results_dir=res", *small],
             tmp_path, site)
    assert p.returncode == 0, p.stderr
    df = results.load(tmp_path / "res", planner="greedy")
    assert sorted(df["lethality"].unique()) == [0.7, 0.9] and df["trial"].nunique() == 2
    assert df["path_len"].max() == 15  # it planned full paths on the 10x10 grid
    assert set(results.load(tmp_path / "res")["planner"]) == {"random", "std_itp", "sig", "tid", "greedy"}

    env = subprocess_env()
    env["PYTHONPATH"] = f"{site}:{env['PYTHONPATH']}"
    out = subprocess.run([sys.executable, "-c", FIGURE, str(tmp_path / "res")], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["Greedy", "(width", "1)", "#8c564b"]
    assert _digest(REPO / "bapp") == before


def test_only_registered_planner_classes_are_accepted(tmp_path):
    site, conf = _external(tmp_path, target="mypkg:not_a_planner")
    p = _run(["planner=greedy", f"hydra.searchpath=[file://{conf}]", "results_dir=res"], tmp_path, site)
    assert p.returncode == 2
    line = p.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    assert "greedy = mypkg:not_a_planner" in line and "not a class registered with bapp.registry.register_planner" in line
