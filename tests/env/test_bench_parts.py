"""make bench's split of one environment move (benchmarks/bench_env.py): the parts it reports
add up to the move it measures, and the README table gets a row for them."""

from __future__ import annotations

import pytest

pytest.importorskip("gymnasium")

from benchmarks.bench_env import env_rows, step_parts  # noqa: E402


def test_a_move_splits_into_observation_info_simulator_and_wrappers():
    p = step_parts(300, repeat=1)
    assert set(p) == {"observation_us", "info_us", "simulator_us", "wrappers_us", "round_work_us",
                      "interface_cap_moves_per_s", "floor_moves_per_s"}
    assert p["observation_us"] > 0 and p["info_us"] > 0 and p["simulator_us"] >= 0 and p["wrappers_us"] >= 0
    assert p["interface_cap_moves_per_s"] == pytest.approx(1e6 / (p["observation_us"] + p["info_us"]))
    assert p["round_work_us"] > 0
    assert p["floor_moves_per_s"] == pytest.approx(1e6 / (p["observation_us"] + p["info_us"] + p["round_work_us"]))
    e = {"single_env_steps_per_s": 1.0, "make_vec_2_async_steps_per_s": 1.0,
         "team_15_robots_20x20_agent_steps_per_s": 1.0, "single_env_move_parts": p,
         "memory": {"after_imports_mb": 1.0, "kernels_mb": 1.0, "env_growth_mb": 1.0}}
    names = [r[0] for r in env_rows(e)]
    assert any("observation / info and mask / simulator" in n for n in names)
    assert any(n.startswith("env: the floor") for n in names)
    del e["single_env_move_parts"]  # a bench.json of an older bench: the table still renders
    assert not any(r[0].startswith("env: the floor") for r in env_rows(e))
