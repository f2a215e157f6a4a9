"""The TissueFolding reference cases A-D and F rerun with the bespoke engine: per-step error tables.

    PYTHONPATH=. python bench/bench_tissuefolding_reference.py            # all cases, all steps
    PYTHONPATH=. python bench/bench_tissuefolding_reference.py D --off actin_z_growth
    PYTHONPATH=. python bench/bench_tissuefolding_reference.py --ablation # each rule off in turn
    PYTHONPATH=. python bench/bench_tissuefolding_reference.py D --reference-rates --engine fenicsx
    PYTHONPATH=. python bench/bench_tissuefolding_reference.py F --off tissue_realignment

Each case's modelinput is imported as a user would (its [tissuefolding_compat] options on), run
to its last step (TissueFolding's: t <= SimulationLength), and compared node by node with
TissueFolding's positions after a rigid (Kabsch) alignment. Prints markdown tables (the ones in
docs/verification.md): max and RMS node error (µm), TissueFolding's own shape change (µm) and
their ratio. ``--off NAME`` sets one compat option to its specification default first (with
the options that are part of it: grid_isotropic_corners goes off with grid_corner_quarter_turns);
``--ablation`` prints the last-step ratio with each option off in turn. ``--reference-rates``
grows case D's elements with TissueFolding's own rates (read back from case C's Fg.csv: the same
map, mesh and pinning) and case F's with its own (its step 2, the first that grows), which
separates the mechanics from the grid-map interpolation; ``--engine``
picks the engine (default: the scenario's). Reads the data in place (the data directory:
--data-dir, MORPHOFOLD_DATA_DIR or ../shared/data).
"""

from __future__ import annotations

import argparse
import time

from morphofold.analysis.tissuefolding_cases import impose_growth_rates, reference_growth_rates, run_reference_case
from morphofold.analysis.tissuefolding_compare import compare_positions, read_reference_positions
from morphofold.config.schema.tissuefolding_compat import TISSUEFOLDING_COMPATIBLE, TissueFoldingCompat
from morphofold.datadir import find_data_dir

CASES = {
    "A": "caseA_prism_uniform",
    "B": "caseB_wing04_uniform",
    "C": "caseC_wing04_grid",
    "D": "caseD_morphogenesis_full_04",
    "F": "caseF_full_06",
}
# Cases whose growth map (same file, mesh, pinning and interpolation) another case's Fg.csv records.
REFERENCE_RATES_FROM = {"D": "C", "F": "F"}


#: Options that are part of another and go off with it (the scene rejects them alone).
PART_OF = {"grid_corner_quarter_turns": ("grid_isotropic_corners",)}


def run_case(data_dir, case: str, off: tuple[str, ...] = (), *, reference_rates: bool = False,
             engine: str | None = None):
    folder = data_dir / "tissuefolding" / "reference" / CASES[case]

    def edit(d):
        d["solver"] = {**d.get("solver", {}), "engine": "bespoke"}  # named: the default is fenicsx
        for name in off:
            for option in (name, *PART_OF.get(name, ())):
                d["tissuefolding_compat"][option] = getattr(TissueFoldingCompat(), option)
        if engine is not None:
            d["solver"] = {**d.get("solver", {}), "engine": engine}

    prepare = None
    if reference_rates:
        rates = reference_growth_rates(data_dir / "tissuefolding" / "reference" / CASES[REFERENCE_RATES_FROM[case]])
        prepare = lambda sim: impose_growth_rates(sim, rates)  # noqa: E731

    t0 = time.perf_counter()
    times, positions = run_reference_case(folder, edit=edit, prepare=prepare, data_dir=data_dir)
    wall = time.perf_counter() - t0
    return compare_positions(times, positions, read_reference_positions(folder)), wall


def table(case: str, comparison, wall_s: float) -> str:
    lines = [f"Case {case} ({len(comparison.rows) - 1} steps, {wall_s:.1f} s):", "",
             "| step | t (h) | max error (µm) | RMS error (µm) | TF shape change (µm) | max / change |",
             "|---|---|---|---|---|---|"]
    for r in comparison.rows:
        lines.append(f"| {r.step} | {r.time_s / 3600:.2f} | {r.max_error_um:.2e} | {r.rms_error_um:.2e} | "
                     f"{r.shape_change_um:.3g} | {r.ratio(comparison.floor_um):.1e} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("cases", nargs="*", metavar="CASE", help="A, B, C, D and/or F (default: all)")
    parser.add_argument("--off", action="append", default=[], choices=list(TISSUEFOLDING_COMPATIBLE))
    parser.add_argument("--ablation", action="store_true")
    parser.add_argument("--reference-rates", action="store_true",
                        help=f"grow with TissueFolding's own rates (cases {', '.join(REFERENCE_RATES_FROM)})")
    parser.add_argument("--engine", choices=("bespoke", "fenicsx"), default=None)
    parser.add_argument("--data-dir", default=None)
    args = parser.parse_args()
    data_dir = find_data_dir(args.data_dir)
    unknown = [c for c in args.cases if c not in CASES]
    if unknown:
        parser.error(f"unknown case(s) {unknown}: choose from {list(CASES)}")
    args.cases = args.cases or list(CASES)
    if args.reference_rates and any(c not in REFERENCE_RATES_FROM for c in args.cases):
        parser.error(f"--reference-rates: only for cases {list(REFERENCE_RATES_FROM)}")
    options = {"reference_rates": args.reference_rates, "engine": args.engine}
    for case in args.cases:
        if args.ablation:
            print(f"Case {case}: worst max error / shape change over the steps")
            for name in ("(none)", *TISSUEFOLDING_COMPATIBLE):
                off = () if name == "(none)" else (name,)
                comparison, _ = run_case(data_dir, case, off, **options)
                print(f"  off: {name:30s} {comparison.worst_ratio:.2e}")
            continue
        comparison, wall = run_case(data_dir, case, tuple(args.off), **options)
        print(table(case, comparison, wall))
        print()


if __name__ == "__main__":
    main()
