"""The heavier versions of tests/stability (minutes; the tests keep the cheap rungs):

1. locking of linear prisms at nu -> 0.5 (plane-strain bilayer against Timoshenko), rows 3-12,
   the spec's 6-point rule against reduced volumetric integration (FEniCSx engine): too slow for
   the suite beyond 9 rows (12 rows: 1440 prisms, ~5 s per solve);
2. the 1000:1 thin ECM strip at 30-120 elements along x (60 and more take 10-20 s each and halve
   steps: the suite runs 30 and 40);
3. random scenes: 60 hypothesis examples per engine (the suite runs 8 and 4; each new mesh size
   costs a JIT compilation of ~1-2 s on the bespoke engine).

    python bench/bench_stability.py [--skip-random]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "tests" / "stability")]

from bilayer_strip import solve_strip  # noqa: E402

from morphofold.bespoke.engine import BespokeEngine  # noqa: E402


def locking_table() -> None:
    from morphofold.fenicsx.engine import FenicsxEngine

    def reduced(mesh, **kw):
        return FenicsxEngine(mesh, **kw, reduced_volumetric=True)

    rows = (3, 6, 9, 12)
    print("\n1. plane-strain bilayer, relative curvature error against Timoshenko (dx = dz = h/rows)")
    print(f"  {'nu':>6} {'rule':>22} " + " ".join(f"{'rows ' + str(r):>10}" for r in rows) + f" {'order':>6}")
    for nu in (0.0, 0.3, 0.45, 0.49, 0.499):
        for name, engine in (("6-point (both engines)", BespokeEngine), ("reduced volumetric", reduced)):
            err = np.array([solve_strip(engine, rows_per_h=r, poisson_ratio=nu).error for r in rows])
            order = np.polyfit(np.log(1.0 / np.array(rows)), np.log(np.abs(err)), 1)[0]
            print(f"  {nu:6.3f} {name:>22} " + " ".join(f"{e:+10.4f}" for e in err) + f" {order:6.2f}")


def ecm_table() -> None:
    print("\n2. thin ECM 25 kPa under 4 µm of 25 Pa cells (plane strain), 2 % growth in 2 steps")
    print(f"  {'ECM um':>7} {'nx':>5} {'error':>9} {'Newton':>7} {'halvings':>8} {'s':>6}")
    for t in (0.1, 0.5):
        for nx in (30, 40, 60, 120):
            t0 = time.perf_counter()
            r = solve_strip(BespokeEngine, rows_per_h=1, poisson_ratio=0.29, t_top=4.0, t_bottom=t, e_top=25.0,
                            e_bottom=25000.0, eps=0.02, length=40.0, nx=nx, layer_rows=(1, 4), steps=2)
            print(f"  {t:7.1f} {nx:5d} {r.error:+9.4f} {r.newton_iterations:7d} {r.halvings:8d} "
                  f"{time.perf_counter() - t0:6.1f}")


def random_scenes(n: int) -> None:
    import test_random_scenes as trs
    from hypothesis import HealthCheck, given, settings

    for engine in ("bespoke", "fenicsx"):
        outcome = {"completed": 0, "failed cleanly": 0}

        @settings(max_examples=n, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
        @given(trs.scene)
        def check(p):
            from morphofold.simulation.simulation import Simulation
            from morphofold.simulation.stepper import StepFailedError

            sim = Simulation(trs._scenario(p, engine))
            try:
                sim.run()
                trs.assert_healthy(sim.model, sim.state)
                outcome["completed"] += 1
            except StepFailedError:
                outcome["failed cleanly"] += 1

        t0 = time.perf_counter()
        check()
        print(f"\n3. random scenes on {engine}: {outcome} in {time.perf_counter() - t0:.0f} s")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-random", action="store_true")
    ap.add_argument("--examples", type=int, default=60)
    a = ap.parse_args()
    locking_table()
    ecm_table()
    if not a.skip_random:
        random_scenes(a.examples)


if __name__ == "__main__":
    main()
