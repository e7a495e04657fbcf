"""Team missions through the runner: identical rows whatever the number of workers."""

import numpy as np
import pandas as pd

from bapp import results
from bapp.run import runner
from bapp.model.config import MissionConfig


def test_team_mission_is_worker_count_invariant(tmp_path):
    m = MissionConfig.from_dict({
        "experiment": "team", "rounds": 4, "path_length": 4, "grid": {"rows": 9, "cols": 9},
        "planner": {"name": "tid", "beam_width": 8},
        "team": {"explorers": 3, "relocate": True, "relocate_every": 2, "tau_safe": 0.45},
    })
    opts = runner.RunnerOptions(progress=False, chunk_trials=1)
    r1 = runner.run(m, trials=3, seed=5, results_dir=tmp_path / "w1", workers=1, options=opts)
    r2 = runner.run(m, trials=3, seed=5, results_dir=tmp_path / "w2", workers=2, options=opts)
    assert r1.ok and r2.ok
    a, b = results.load(tmp_path / "w1"), results.load(tmp_path / "w2")
    assert len(a) == 3 * 4 * 3
    pd.testing.assert_frame_equal(a.drop(columns="path_cells"), b.drop(columns="path_cells"))
    assert all(np.array_equal(x, y) for x, y in zip(a["path_cells"], b["path_cells"]))
    assert set(a["n_robots"]) == {3} and set(a["robot"]) == {0, 1, 2}
