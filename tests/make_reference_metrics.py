"""Regenerate tests/data/reference_metrics.json (run by hand, only when a change of results
is intended and explained in the commit): 10 s of every scenario with every stack."""

from __future__ import annotations

import json
from pathlib import Path

from quadmrac.analysis.experiments import CONTROLLERS, SCENARIOS
from quadmrac.analysis.metrics import flight_metrics
from quadmrac.world.scenario import load_scenario
from quadmrac.sim.simulate import simulate

DURATION = 10.0


def compute() -> list[dict]:
    rows = []
    for s in SCENARIOS:
        sc = load_scenario(s)
        for c in CONTROLLERS:
            m = flight_metrics(simulate(sc, c, duration=DURATION), sc.params.w_max)
            m.pop("wall_s")
            rows.append(m)
    return rows


if __name__ == "__main__":
    path = Path(__file__).parent / "data" / "reference_metrics.json"
    path.write_text(json.dumps(compute(), indent=1) + "\n")
    print(f"wrote {path}")
