"""What two cores give this machine, without bapp's runner: the worker benchmark's yardstick.

``python -m benchmarks._ceiling START COUNT`` warms up (imports, compiled kernels), sleeps
until the wall-clock time START, runs trials 0 .. COUNT-1 of the default experiment with
``bapp.model.mission.simulate`` and prints when it began (START, or later if warming up took
longer) and when it finished, as wall-clock times. One such
process alone, against two doing the same from the same instant, gives the speed-up of the
trial work itself on two cores (no start-up, no pool, no result writing).
"""

from __future__ import annotations

import sys
import time


def main(argv: list[str]) -> int:
    start, count = float(argv[0]), int(argv[1])
    from bapp.model.config import MissionConfig
    from bapp.model.mission import simulate, warm_up

    cfg = MissionConfig()
    warm_up()
    while time.time() < start:
        time.sleep(0.001)
    began = time.time()
    for trial in range(count):
        simulate(cfg, 0, trial)
    print(f"{began:.6f} {time.time():.6f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
