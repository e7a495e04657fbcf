"""Do two checkouts of bapp plan the same missions? For kernel changes that reorder floating point.

    python -m benchmarks.same_decisions OLD_TREE NEW_TREE [trials]

runs 4 planners x 4 configurations (default 10x10 at lethality 0.9 and 0.7, 15 robots on
20x20, the be_prior objective) for `trials` trials each, three large maps (100x100 with 40
robots, 300x300 with 120 relocating robots, the large preset's 1000x1000 with 500) for one or
two trials, and the joint posterior (TID, and Std-ITP's mutual_info objective) for up to three,
in both source trees (each in its own
process, so each uses its own code and numba cache), then compares every deployment: the
path and the outcome must be identical, and the map's entropy after the round equal within
ENTROPY_TOL (rounding: the joint belief's marginals are sums of sampled conditionals, whose
last bits a change of formula moves; a chain that took another draw would move them by its
Monte Carlo error, 1e-3). It reports the largest differences of the entropy and of the planned
gain. Exit code 1 when any deployment differs.
"""

from __future__ import annotations

import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

#: largest difference of the normalised entropy after a round that counts as the same
ENTROPY_TOL = 1e-12

CONFIGS = [
    {"planner": {"name": p}, **extra}
    for p in ("std_itp", "sig", "tid", "random")
    for extra in ({"lethality": 0.9}, {"lethality": 0.7, "rounds": 60},
                  {"grid": {"rows": 20, "cols": 20}, "team": {"explorers": 15}, "rounds": 12},
                  {"lethality": 0.8, "rounds": 40})
]
for c in CONFIGS[3::4]:
    if c["planner"]["name"] in ("sig", "tid"):  # the planners that read an objective
        c["planner"]["objective"] = "be_prior"
# large maps, where the robots plan in a window of the map (bapp.model.team.round_frame): one trial
# each ("trials" caps the count), relocation every round from the second on
LARGE = [
    {"planner": {"name": "tid"}, "grid": {"rows": 100, "cols": 100}, "team": {"explorers": 40}, "rounds": 3,
     "trials": 2},
    {"planner": {"name": "sig"}, "grid": {"rows": 300, "cols": 300}, "team": {"explorers": 120, "relocate": True,
     "relocate_every": 1}, "rounds": 3, "trials": 1},
]
CONFIGS += LARGE
# the large preset's map and team (1000x1000, 500 relocating TID robots), two rounds; the joint
# posterior (exact enumeration and Gibbs) with TID and with Std-ITP's mutual_info objective
CONFIGS += [
    {"planner": {"name": "tid"}, "grid": {"rows": 1000, "cols": 1000}, "team": {"explorers": 500, "relocate": True},
     "rounds": 2, "trials": 1},
    {"planner": {"name": "tid"}, "belief": {"model": "joint"}, "rounds": 40, "trials": 3},
    {"planner": {"name": "std_itp", "objective": "mutual_info"}, "belief": {"model": "joint"}, "lethality": 0.7,
     "rounds": 40, "trials": 3},
]

_CHILD = """
import pickle, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
try:  # the layered package (bapp.model), or a tree from before the move
    from bapp.model.config import MissionConfig
    from bapp.model.mission import simulate
except ImportError:
    from bapp.config import MissionConfig
    from bapp.mission import simulate
configs, trials = pickle.loads(bytes.fromhex(sys.argv[2])), int(sys.argv[3])
out = {}
for k, d in enumerate(configs):
    d = dict(d)
    cap = d.pop("trials", trials)
    cfg = MissionConfig.from_dict(d)
    for t in range(min(trials, cap)):
        out[(k, t)] = [(tuple(np.asarray(r["path_cells"]).tolist()), bool(r["failed"]), r["entropy"], r["gain"])
                       for r in simulate(cfg, 0, t)]
with open(sys.argv[4], "wb") as fh:
    pickle.dump(out, fh)
"""


def run_tree(tree: str, trials: int, dest: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _CHILD, str(Path(tree).resolve()), pickle.dumps(CONFIGS).hex(),
                             str(trials), str(dest)])


def main(argv: list[str]) -> int:
    if len(argv) not in (2, 3):
        print(__doc__, file=sys.stderr)
        return 2
    trials = int(argv[2]) if len(argv) == 3 else 8
    with tempfile.TemporaryDirectory() as tmp:
        procs = [run_tree(t, trials, Path(tmp) / f"{i}.pkl") for i, t in enumerate(argv[:2])]
        if any(p.wait() != 0 for p in procs):
            return 2
        a, b = (pickle.loads((Path(tmp) / f"{i}.pkl").read_bytes()) for i in range(2))
    deployments, differing, max_gain, max_entropy = 0, [], 0.0, 0.0
    for key in a:
        for x, y in zip(a[key], b[key]):
            deployments += 1
            if x[:2] != y[:2] or not abs(x[2] - y[2]) <= ENTROPY_TOL:
                differing.append(key)
                break
            max_gain = max(max_gain, abs(x[3] - y[3]))
            max_entropy = max(max_entropy, abs(x[2] - y[2]))
        if len(a[key]) != len(b[key]) and key not in differing:
            differing.append(key)
    print(f"{len(a)} trials, {deployments} deployments compared; trials that differ: {len(differing)} "
          f"{sorted(differing)[:10]}; largest entropy difference {max_entropy:.1e}, planned-gain difference {max_gain:.1e}")
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
