"""Compile (or load from the on-disk cache) every kernel entry point the package calls.

The first use of a kernel after an install compiles it (``startup.cold_compile_s`` of
``dz-bench``: about half a minute for the closed loop on this machine); later processes load it
from the cache in well under a second. :func:`warm_up` does that once, up front, for every
scenario's plant and law, the per-sample entry points the nodes call, the offline loop and the
batch engine, so that the first node or run after an install starts at cache speed. The test
session calls it before any test (``test/conftest.py``), so no test's timeout pays a compile.
"""
from __future__ import annotations

import time

from dz_control.batch import simulate_batch
from dz_control.config import build_control_law
from dz_control.scenario import SCENARIOS, load_scenario
from dz_control.simulate import simulate
from dz_plant.config import build_plant

__all__ = ['warm_up']


def warm_up() -> float:
    """Run every scenario for a few samples through each entry point; returns the wall time (s)."""
    start = time.perf_counter()
    for name in SCENARIOS:
        sections = load_scenario(name)
        _, sim = build_plant(sections['plant'])
        law, _ = build_control_law(sections['controller'])
        m = sim.measure()
        sim.step(law.compute_values(m.t, m.position, m.velocity, sim.dt)[0])
        simulate(sections['plant'], sections['controller'], 0.002)
    pmsm = load_scenario('pmsm')
    simulate_batch(pmsm['plant'], pmsm['controller'], 0.002, n=2)
    return time.perf_counter() - start
