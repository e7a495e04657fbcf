"""conf/: every preset and group option composes, validates and says what docs/model.md §8 says."""

from __future__ import annotations

import dataclasses
import itertools
import re
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

import bapp.run.appconfig  # noqa: F401  (registers the schema)
from bapp.run.sweep import build_job
from bapp.model.config import MissionConfig

CONF = Path(__file__).resolve().parents[2] / "conf"


@pytest.fixture(scope="module")
def hydra_conf():
    with initialize_config_module(config_module="bapp.conf", version_base="1.3"):
        yield


def _compose(*overrides, hydra=False):
    return compose(config_name="config", overrides=list(overrides), return_hydra_config=hydra)


def _sweep(cfg) -> dict:
    return dict(OmegaConf.to_container(cfg.hydra.sweeper.params) or {})


def test_default_is_single_sig_at_0_9_on_10x10_and_matches_the_model_defaults(hydra_conf):
    job = build_job(_compose(), check_files=False)
    m = job.mission
    assert (m.planner.name, m.lethality, m.grid.rows, m.grid.cols, m.team.explorers) == ("sig", 0.9, 10, 10, 1)
    assert 1 <= job.trials <= 10 and job.workers is None and job.options.start_method == "spawn"
    assert str(job.results_dir).endswith("outputs/results")
    # the YAML repeats the model defaults for documentation; it must not drift from config.py
    assert m.to_dict() == dataclasses.replace(MissionConfig()).to_dict()


@pytest.mark.parametrize("override, check", [
    ("planner=random", lambda m: m.planner.name == "random"),
    ("planner=std_itp", lambda m: m.planner.name == "std_itp" and m.planner.beam_width == 64),
    ("planner=sig", lambda m: m.planner.name == "sig" and (m.planner.alpha_min, m.planner.alpha_max) == (0.3, 1.5)),
    ("planner=tid", lambda m: m.planner.name == "tid" and m.planner.alphas == [0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0]),
    ("world=bernoulli", lambda m: m.world.hazard == "bernoulli" and m.world.density == 0.2),
    ("world=clusters", lambda m: m.world.hazard == "clusters" and m.world.count == 3),
    ("team=single", lambda m: m.team.explorers == 1 and not m.team.relocate),
    ("team=radial", lambda m: m.team.explorers > 1 and m.team.partition == "radial" and not m.team.relocate),
    ("team=relocating", lambda m: m.team.relocate and m.team.relocate_every == 5),
])
def test_every_group_option_composes_and_validates(hydra_conf, override, check):
    assert check(build_job(_compose(override), check_files=False).mission)


def test_fig3(hydra_conf):
    cfg = _compose("experiment=fig3", hydra=True)
    assert _sweep(cfg) == {"planner": "random,std_itp,sig,tid", "lethality": "0.7,0.9"}
    for planner, lam in itertools.product(["random", "std_itp", "sig", "tid"], [0.7, 0.9]):
        job = build_job(_compose("experiment=fig3", f"planner={planner}", f"lethality={lam}"), check_files=False)
        m = job.mission
        assert (m.experiment, m.planner.name, m.lethality) == ("fig3", planner, lam)
        assert (m.grid.rows, m.grid.cols, m.path_length, m.rounds, m.team.explorers, job.trials) == \
            (10, 10, 15, 100, 1, 25)


def test_fig5a(hydra_conf):
    cfg = _compose("experiment=fig5a", hydra=True)
    assert _sweep(cfg) == {"team.explorers": "3,5,7,15"}
    for n in (3, 5, 7, 15):
        job = build_job(_compose("experiment=fig5a", f"team.explorers={n}"), check_files=False)
        m = job.mission
        assert (m.planner.name, m.lethality, m.team.explorers, m.effective_path_length) == ("tid", 0.9, n, 15)
        assert (m.grid.rows, m.grid.cols, m.rounds, job.trials, m.team.relocate) == (20, 20, 40, 25, False)
        assert m.team.partition == "radial" and m.budget.energy is None


def test_fig5b_budget_gives_the_papers_team_shapes(hydra_conf):
    cfg = _compose("experiment=fig5b", hydra=True)
    assert _sweep(cfg) == {"team.explorers": "15,7,5,3"}
    shapes = []
    for n in (15, 7, 5, 3):
        m = build_job(_compose("experiment=fig5b", f"team.explorers={n}"), check_files=False).mission
        assert (m.planner.name, m.team.relocate, m.budget.energy, m.rounds) == ("tid", True, 105, 40)
        shapes.append((n, m.effective_path_length))
    assert shapes == [(15, 7), (7, 15), (5, 21), (3, 35)]


def test_smoke_is_tiny_and_sweeps_all_planners(hydra_conf):
    cfg = _compose("experiment=smoke", hydra=True)
    assert _sweep(cfg) == {"planner": "random,std_itp,sig,tid"}
    job = build_job(_compose("experiment=smoke"), check_files=False)
    m = job.mission
    assert m.grid.rows * m.grid.cols <= 36 and m.rounds <= 5 and job.trials <= 2


def test_hydra_itself_refuses_misspelt_keys_and_wrong_types(hydra_conf):
    with pytest.raises(ConfigCompositionException):
        _compose("lethalty=0.5")
    with pytest.raises(ConfigCompositionException):
        _compose("planner.beam_widht=3")
    with pytest.raises(ConfigCompositionException):
        _compose("trials=many")
    with pytest.raises(ConfigCompositionException):
        _compose("grid.allow_stay=maybe")


def test_hydra_never_changes_directory_and_writes_under_outputs_hydra(hydra_conf):
    h = _compose(hydra=True).hydra
    assert h.job.chdir is False
    assert h.run.dir.startswith("outputs/hydra/") and h.sweep.dir.startswith("outputs/hydra/")


def test_every_number_in_conf_is_explained():
    """DESIGN: numbers a user can change carry a comment (a line's own or its block's)."""
    number = re.compile(r"^\s*[\w.]+:\s*(-?[\d.]+(e-?\d+)?|\[[\d., ]+\])\s*(#.*)?$")
    missing = []
    for path in sorted(CONF.rglob("*.yaml")):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            m = number.match(line)
            if m and not m.group(3):
                missing.append(f"{path.relative_to(CONF)}:{i}: {line.strip()}")
    assert not missing, "numbers without a comment:\n" + "\n".join(missing)


def test_each_planner_is_typed_by_its_own_schema(hydra_conf):
    from bapp.model.config import RandomConfig, SigConfig

    cfg = _compose("planner=sig", "planner.epsilon=0.3")
    assert OmegaConf.get_type(cfg.planner) is SigConfig
    assert build_job(cfg, check_files=False).mission.planner.epsilon == 0.3
    assert OmegaConf.get_type(_compose("planner=random").planner) is RandomConfig
    assert OmegaConf.to_container(_compose("planner=random").planner) == {"name": "random"}


@pytest.mark.parametrize("argv, line", [
    (["planner=random", "planner.epsilon=0.3"], "planner.epsilon=0.3: unknown key for planner random; allowed: name"),
    (["planner=std_itp", "planner.alphas=[1.0]"],
     "planner.alphas=[1.0]: unknown key for planner std_itp; allowed: name, beam_width"),
    (["planner=sig", "planner.epsilno=0.3"], "planner.epsilno=0.3: unknown key for planner sig; allowed: name, "),
    (["planner=astar"], "planner=astar: no such planner option; allowed: learned, random, sig, std_itp, tid"),
])
def test_a_key_the_planner_does_not_read_is_refused_in_one_line(argv, line, tmp_path):
    from bapp.run import sweep

    with pytest.raises(sweep.Refused) as info:
        sweep.compose_jobs([*argv, f"results_dir={tmp_path}"])
    problem = str(info.value)
    assert problem.startswith(line) and "\n" not in problem


def test_the_planner_group_is_the_registered_config_classes_with_no_yaml_and_no_schema_names():
    """Each option of the planner group is a registered planner's config class under its own
    name (bapp.run.planner_source); bapp ships no planner YAML, and no `<name>_schema` option."""
    from hydra.core.object_type import ObjectType

    from bapp.model import registry
    from bapp.run.planner_source import PlannerConfigSource

    assert not (CONF / "planner").exists()
    source = PlannerConfigSource("bapp", "bapp-planners://")
    assert source.list("planner", ObjectType.CONFIG) == sorted(registry.planner_names())
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()  # an earlier test composed through bapp.run.sweep, which clears it
    with initialize_config_module(config_module="bapp.conf", version_base="1.3"):
        for spec in registry.planner_specs():
            assert OmegaConf.get_type(_compose(f"planner={spec.name}").planner) is spec.config
