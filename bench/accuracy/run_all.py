"""Run every accuracy ladder of bench/accuracy/ and rewrite the measured part of docs/accuracy.md.

    python bench/accuracy/run_all.py                 # all four (the Fig. 5G one takes ~25 min)
    python bench/accuracy/run_all.py bilayer uniform_disc
    python -m morphofold.study.accuracy --regenerate-docs   # docs only, from bench/results/accuracy/

Each ladder's study goes to bench/results/accuracy/NAME/ (study.csv, pareto.png, study.md); every
run is a fresh process (its own peak memory; mpirun for the MPI knob).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from morphofold.study.accuracy import load_ladder, regenerate_docs, run_study  # noqa: E402

LADDERS = ("bilayer", "uniform_disc", "wing_disc_fold", "wing_disc_ecm")


def main(names: list[str]) -> None:
    for name in names or LADDERS:
        t = time.perf_counter()
        ladder = load_ladder(ROOT / "bench" / "accuracy" / f"{name}.toml")
        run_study(ladder, ROOT / "bench" / "results" / "accuracy" / name, progress=print)
        print(f"{name}: {time.perf_counter() - t:.0f} s")
    print(regenerate_docs(ROOT / "bench" / "results" / "accuracy", ROOT / "docs" / "accuracy.md"))


if __name__ == "__main__":
    main(sys.argv[1:])
