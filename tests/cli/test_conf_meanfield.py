"""conf/experiment/meanfield.yaml (issue 12): the fig3 world, both beliefs, every cell valid."""

from __future__ import annotations

import itertools

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

import bapp.cli.run  # noqa: F401  (registers the schema)
from bapp.run.sweep import build_job


@pytest.fixture(scope="module")
def hydra_conf():
    with initialize_config_module(config_module="bapp.conf", version_base="1.3"):
        yield


def test_meanfield_preset_cells_compose_and_validate(hydra_conf):
    cfg = compose(config_name="config", overrides=["experiment=meanfield"], return_hydra_config=True)
    params = {k: str(v).split(",") for k, v in OmegaConf.to_container(cfg.hydra.sweeper.params).items()}
    assert params == {"planner": ["std_itp", "tid"], "belief.model": ["mean_field", "joint"],
                      "lethality": ["0.7", "0.9"]}
    for values in itertools.product(*params.values()):
        over = ["experiment=meanfield"] + [f"{k}={v}" for k, v in zip(params, values)]
        m = build_job(compose(config_name="config", overrides=over), check_files=False).mission
        assert (m.grid.rows, m.grid.cols, m.path_length, m.rounds, m.team.explorers) == (10, 10, 15, 100, 1)
        assert m.belief.track_joint and m.experiment == "meanfield"
    job = build_job(compose(config_name="config", overrides=[
        "experiment=meanfield", "planner=std_itp", "belief.model=joint", "planner.objective=mutual_info"]),
        check_files=False)
    assert job.trials == 25 and job.mission.planner.objective == "mutual_info"
