"""A planner from a package outside bapp, installed with pip, chosen by its name.

The first test runs the walkthrough of docs/extending.md ("A new planner") as written: it
writes the files the document shows, runs its ``pip install`` (into a folder of the test,
``--target``, so the test venv is left alone) and its ``bapp-run`` commands (with a few
overrides that make them small). No YAML of bapp and no ``hydra.searchpath`` are involved.
The others check that a broken plug-in breaks only the commands that select it.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from bapp import results
from bapp.run import store
from conftest import REPO, subprocess_env, tree_digest

BAPP_RUN = str(Path(sys.executable).parent / "bapp-run")
BAPP_FIGURES = str(Path(sys.executable).parent / "bapp-figures")
SMALL = ["trials=2", "rounds=3", "workers=1", "runner.progress=false"]


def walkthrough() -> tuple[dict[str, str], list[str]]:
    """The files (path -> text) and the shell commands of the planner walkthrough."""
    text = (REPO / "docs" / "extending.md").read_text()
    start = text.index("## A new planner")
    section = text[start:text.index("\n## ", start + 1)]  # up to the next section (belief models)
    files, commands = {}, []
    pieces = section.split("```")
    for prose, block in zip(pieces[0::2], pieces[1::2]):
        lang, _, body = block.partition("\n")
        names = re.findall(r"\*\*`(greedy-planner/[^`]+)`\*\*", prose)
        if lang == "bash":
            commands += [ln.split("#")[0].strip() for ln in body.splitlines() if ln.strip()]
        elif names:
            files[names[-1]] = body
    return files, commands


def _env(site: Path, **extra) -> dict:
    env = subprocess_env(**extra)
    env["PYTHONPATH"] = f"{site}:{env['PYTHONPATH']}"
    return env


def _shell(command: str, cwd: Path, site: Path, extra: list[str] = (), **env) -> subprocess.CompletedProcess:
    """A command of the walkthrough: its ``pip install`` into ``site``, its ``bapp-run`` with
    ``extra`` overrides."""
    argv = shlex.split(command)
    if argv[:2] == ["pip", "install"]:
        argv = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), *argv[2:]]
    elif argv[0] == "bapp-run":
        argv = [BAPP_RUN, *argv[1:], *extra]
    else:
        raise AssertionError(f"the walkthrough runs only pip install and bapp-run: {command}")
    return subprocess.run(argv, cwd=cwd, env=_env(site, **env), capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The walkthrough's package, written from the document and installed by its pip command."""
    root = tmp_path_factory.mktemp("walkthrough")
    files, commands = walkthrough()
    assert set(files) == {"greedy-planner/pyproject.toml", "greedy-planner/mypkg/__init__.py",
                          "greedy-planner/mypkg/conf/planner/greedy.yaml"}
    for name, body in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(body)
    site = root / "site"
    pip = [c for c in commands if c.startswith("pip ")]
    assert pip == ["pip install ./greedy-planner"]
    p = _shell(pip[0], root, site)
    assert p.returncode == 0, p.stderr
    assert "greedy = mypkg:GreedyPlanner" in (site / "mypkg-0.1.dist-info" / "entry_points.txt").read_text()
    return root, site, [c for c in commands if c.startswith("bapp-run")]


def test_the_walkthrough_installs_a_planner_chosen_by_name_with_its_shipped_defaults(installed):
    root, site, commands = installed
    before = tree_digest(REPO / "bapp")
    show, run, sweep = commands
    p = _shell(show, root, site)  # bapp-run --cfg job planner=greedy
    assert p.returncode == 0, p.stderr
    assert "planner:\n  name: greedy\n  width: 2\n" in p.stdout  # the YAML the package ships
    p = _shell(run, root, site, ["results_dir=res", *SMALL])  # planner=greedy planner.width=4
    assert p.returncode == 0, p.stderr
    df = results.load(root / "res", planner="greedy")
    assert df["trial"].nunique() == 2 and df["path_len"].max() == 15
    (h,) = df["config_hash"].unique()
    assert store.read_manifest(root / "res", h)["config"]["planner"] == {"name": "greedy", "width": 4}
    p = _shell(run.replace("width=4", "width=0"), root, site, ["results_dir=res", *SMALL])
    assert p.returncode == 2 and p.stderr.strip() == "bapp-run: error: planner.width=0: must be an integer >= 1"
    assert "-m experiment=fig3 planner=random,std_itp,sig,tid,greedy" in sweep
    assert tree_digest(REPO / "bapp") == before


PRESET = """\
# @package _global_
# a preset of the user's own that picks the plug-in and sweeps it against tid
defaults:
  - override /planner: greedy
experiment: mine
hydra:
  sweeper:
    params:
      planner: greedy,tid
"""


@pytest.mark.slow  # in make test-slow (CI): keeps make test under 5 min on 2 cores
def test_a_preset_names_the_installed_planner(installed, tmp_path):
    _, site, _ = installed
    (tmp_path / "conf" / "experiment").mkdir(parents=True)
    (tmp_path / "conf" / "experiment" / "mine.yaml").write_text(PRESET)
    where = f"hydra.searchpath=[file://{tmp_path / 'conf'}]"  # the preset's own folder, not the planner's
    p = subprocess.run([BAPP_RUN, "--cfg", "job", "+experiment=mine", where], cwd=tmp_path, env=_env(site),
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "planner:\n  name: greedy\n  width: 2\n" in p.stdout
    p = subprocess.run([BAPP_RUN, "-m", "+experiment=mine", where, "results_dir=res", *SMALL], cwd=tmp_path,
                       env=_env(site), capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    df = results.load(tmp_path / "res")
    assert set(df["planner"]) == {"greedy", "tid"} and set(df["experiment"]) == {"mine"}


FIG3 = textwrap.dedent("""
    import sys
    from bapp import results
    from bapp.run import store
    from bapp.figures import fig3
    fig = fig3.build_fig3(results.load(sys.argv[1]))
    for line in fig.axes[0].get_lines():
        print(line.get_label(), line.get_color())
""")


@pytest.mark.slow
def test_the_walkthrough_sweep_is_drawn_in_fig3_and_the_report(installed, tmp_path):
    root, site, commands = installed
    sweep = commands[2]
    p = _shell(sweep, tmp_path, site, ["results_dir=res", *SMALL])
    assert p.returncode == 0, p.stderr
    assert set(results.load(tmp_path / "res")["planner"]) == {"random", "std_itp", "sig", "tid", "greedy"}
    out = subprocess.run([sys.executable, "-c", FIG3, str(tmp_path / "res")], env=_env(site), capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "Greedy #8c564b" in out.stdout.splitlines()
    # bapp-figures, at the scale of the sweep: the preset's cells, and greedy's rows beside them
    p = subprocess.run([BAPP_FIGURES, "--only", "fig3", "--no-run", "--results", "res", "--out", "figs", *SMALL],
                       cwd=tmp_path, env=_env(site), capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    report = (tmp_path / "figs" / "REPORT.md").read_text()
    assert "Greedy" in report and "MISSING DATA" not in p.stderr


# ---------------------------------------------------------------------- broken plug-ins
BROKEN = '''
from dataclasses import dataclass

from bapp.model.config import PlannerConfig
from bapp.model.planners import Plan, Planner
from bapp.model.registry import register_planner


@dataclass
class WalkerConfig(PlannerConfig):
    name: str = "walker"
    walks: int = 64.5  # the wrong type


@register_planner(name="walker", config=WalkerConfig, label="Walker", color="#000000", abbrev="W")
class Walker(Planner):
    def plan(self, req):
        return Plan(req.allowed.nonzero()[0][:1], 1.0, 0.0, 1)
'''


@pytest.fixture(scope="module")
def broken(tmp_path_factory):
    """Three plug-ins that cannot load, declared as an installed distribution's entry points."""
    site = tmp_path_factory.mktemp("broken")
    (site / "brokenpkg").mkdir()
    (site / "brokenpkg" / "__init__.py").write_text("")
    (site / "brokenpkg" / "walker.py").write_text(BROKEN)
    (site / "brokenpkg" / "crash.py").write_text("import a_module_that_is_not_installed\n")
    (site / "brokenpkg" / "other.py").write_text("def not_a_planner(cfg, rng):\n    return None\n")
    info = site / "brokenpkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: brokenpkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[bapp.planners]\nwalker = brokenpkg.walker:Walker\n"
                                           "crash = brokenpkg.crash:Crash\nnotreg = brokenpkg.other:not_a_planner\n")
    return site


def _run(args, cwd, site, **env):
    return subprocess.run([BAPP_RUN, *args], cwd=cwd, env=_env(site, **env), capture_output=True, text=True,
                          timeout=300)


def test_a_broken_plugin_leaves_the_other_planners_working(broken, tmp_path):
    p = _run(["planner=tid", "results_dir=res", "trials=1", "rounds=2", "workers=1", "runner.progress=false"],
             tmp_path, broken)
    assert p.returncode == 0, p.stderr
    assert set(results.load(tmp_path / "res")["planner"]) == {"tid"}


def test_help_lists_a_broken_plugin_as_unavailable_with_its_reason(broken, tmp_path):
    p = _run(["--help"], tmp_path, broken)
    assert p.returncode == 0, p.stderr
    group = next(line for line in p.stdout.splitlines() if line.startswith("planner: "))
    assert group == "planner: learned, random, sig, std_itp, tid"  # no internal schema name, no broken plug-in
    lines = p.stdout.splitlines()
    assert ("  walker: unavailable (WalkerConfig.walks defaults to 64.5, which is not of its declared type int)"
            in lines)
    assert "  crash: unavailable (ModuleNotFoundError: No module named 'a_module_that_is_not_installed')" in lines
    assert any(line.startswith("  notreg: unavailable (") and "not a class registered" in line for line in lines)
    assert "_schema" not in p.stdout


@pytest.mark.parametrize("name, words", [
    ("walker", ["planner walker", "WalkerConfig.walks", "64.5"]),
    ("crash", ["planner crash", "brokenpkg.crash:Crash", "No module named 'a_module_that_is_not_installed'"]),
    ("notreg", ["notreg = brokenpkg.other:not_a_planner", "not a class registered with bapp.model.registry.register_planner"]),
])
def test_selecting_a_broken_plugin_is_one_line_and_a_switch_shows_the_traceback(broken, tmp_path, name, words):
    p = _run([f"planner={name}", "results_dir=res"], tmp_path, broken)
    assert p.returncode == 2
    line = p.stderr.strip()
    assert "\n" not in line and "Traceback" not in line and line.startswith("bapp-run: error: ")
    assert all(w in line for w in words), line
    for switch in ("BAPP_DEBUG", "HYDRA_FULL_ERROR"):
        p = _run([f"planner={name}", "results_dir=res"], tmp_path, broken, **{switch: "1"})
        assert p.returncode == 2 and "Traceback (most recent call last)" in p.stderr, switch
        assert p.stderr.strip().splitlines()[-1] == line  # the same line, last
        if name != "notreg":  # the plug-in's own frame: where its author's bug is
            assert str(broken / "brokenpkg") in p.stderr


def test_completion_offers_planner_names_and_no_schema(broken, tmp_path):
    p = subprocess.run([BAPP_RUN, "-sc", "query=bash"], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                       env=_env(broken, COMP_LINE="bapp-run planner=", COMP_POINT="17"))
    assert p.returncode == 0, p.stderr
    offered = set(p.stdout.split())
    assert {"planner=random", "planner=std_itp", "planner=sig", "planner=tid"} <= offered
    assert not any("schema" in o for o in offered)
