"""How close clean data comes to each physical cross-check's threshold
(:mod:`tireforce.estimator.plausibility`): the largest share of the threshold reached
(1.0 = it would fire) and the steps on which a check fired, over every simulated scenario
with seeds 0 and 1 (the reference car) and the real RAV4 drive.

    .venv/bin/python benchmarks/plausibility_margins.py
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from tireforce.config import load_config
from tireforce.estimator import plausibility
from tireforce.replay import load_estimates_db, load_replay_profile, replay_log
from tireforce.sim import SCENARIOS, simulate

REPO = Path(__file__).resolve().parents[1]
RAV4_LOG = REPO / "tests/data/toyota_rav4/toyota_rav4_2017_comma2k19_seg40.log"

made: list[plausibility.Plausibility] = []
_init = plausibility.Plausibility.__init__


def _recording_init(self: plausibility.Plausibility, *args: Any) -> None:
    _init(self, *args)
    self.record = True
    made.append(self)


def main() -> int:
    plausibility.Plausibility.__init__ = _recording_init  # type: ignore[method-assign]
    worst = dict.fromkeys(plausibility.CHECKS, 0.0)
    where = dict.fromkeys(plausibility.CHECKS, "")
    fired = 0.0
    runs: list[tuple[str, Any, Path, Any]] = []
    ref = load_config(REPO / "config/tireforce.yaml")
    for name in SCENARIOS:
        for seed in (0, 1):
            runs.append((f"{name} seed {seed}", ref, Path(name), simulate(name, ref, seed)))
    rav4 = load_config(REPO / "config/toyota_rav4.yaml")
    runs.append(("RAV4 drive", rav4, RAV4_LOG, None))
    for label, config, path, sim in runs:
        made.clear()
        replay_log(config, load_replay_profile(config), load_estimates_db(config), path,
                   frames=iter(sim.frames) if sim is not None else None)
        p = made[-1]
        fired += p.fired
        line = ", ".join(f"{k} {v:.2f}" for k, v in p.worst.items())
        print(f"{label:<28} fired {p.fired:.0f}: {line}")
        for k, v in p.worst.items():
            if v > worst[k]:
                worst[k], where[k] = v, label
    print()
    print("largest share of each threshold reached (1.0 = fires):")
    for k in plausibility.CHECKS:
        print(f"  {k:<9} {worst[k]:.2f} ({where[k] or 'never checked'})")
    print(f"steps on which a check fired: {fired:.0f}")
    return 0 if fired == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
