"""What accuracy costs in time: one scene run over a ladder of settings (``morphofold study accuracy``).

The orchestration of a study: each knob of the ladder (``morphofold.study.ladder``, its file
format) is varied alone from the base scene (the others at the base), every rung is run and
measured (``morphofold.study.runs``: a fresh process per run unless ``in_process``), the
reference and the errors come from ``morphofold.study.reference`` (Richardson limits,
``morphofold.study.richardson``), and ``morphofold.study.tables`` writes the outputs.

Outputs in the study folder: ``study.csv`` (one row per run), ``pareto.png`` (error against wall
time, log-log, one marker per knob), ``study.md`` (the runs, the observed orders, the cost of
each knob, the cheapest settings for 5 %, 1 % and 0.1 %), ``study.json``.

``python -m morphofold.study.accuracy --regenerate-docs`` rewrites the measured part of
docs/accuracy.md from bench/results/accuracy/*/.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

from morphofold.cli.exit_codes import EXIT_INPUT
from morphofold.study.ladder import Knob, Ladder, LadderError, apply_overrides, default_ladder, load_ladder
from morphofold.study.reference import StudyResult, analyse
from morphofold.study.richardson import fitted_order, richardson_limit, solved_order
from morphofold.study.runs import RunRecord, run_isolated, run_one
from morphofold.study.tables import CSV_COLUMNS, TARGETS, write_outputs

__all__ = [
    "Knob", "Ladder", "LadderError", "RunRecord", "StudyResult", "load_ladder", "default_ladder", "run_study",
    "apply_overrides", "richardson_limit", "solved_order", "fitted_order", "TARGETS", "CSV_COLUMNS",
    "run_one", "run_isolated", "reanalyse", "regenerate_docs",
]


def _runs_of(ladder: Ladder, quick: bool) -> list[tuple[Knob, Any, dict]]:
    runs = []
    for knob in ladder.knobs:
        values = knob.values
        if quick and knob.refines and len(values) > 3:
            values = values[-3:]
        for v in values:
            runs.append((knob, v, {**ladder.set, **knob.set, knob.key: v}))
    return runs


def _key(overrides: dict) -> str:
    return json.dumps(overrides, sort_keys=True, default=str)


def run_study(ladder: Ladder, out_dir: str | os.PathLike[str] | None = None, *, quick: bool = False,
              in_process: bool = False, progress=None, data_dir: str | None = None) -> StudyResult:
    """Run every rung of the ladder (a run shared by several knobs, such as the base, once) and
    write the outputs into ``out_dir`` (study.csv, pareto.png, study.md, study.json)."""
    from morphofold.config.loader import dump_scenario_toml, scenario_from_dict
    from morphofold.config.toml_io import read_toml_file

    scene_dict = read_toml_file(ladder.scene, what="scenario file")
    if data_dir is not None:
        scene_dict.setdefault("scenario", {})["data_dir"] = str(data_dir)
    base_dir = str(Path(ladder.scene).resolve().parent)
    source = str(ladder.scene)
    base_scene = scenario_from_dict(apply_overrides(scene_dict, ladder.set), source, base_dir=base_dir)
    # the base run is the rung of each knob whose value is the scene's own (after [set])
    cache: dict[str, dict] = {}
    records: list[RunRecord] = []
    plan = _runs_of(ladder, quick)

    def canonical(overrides: dict) -> str:
        """The resolved scenario (defaults filled in) and the special keys: equal runs, equal keys."""
        resolved = scenario_from_dict(apply_overrides(scene_dict, overrides), source, base_dir=base_dir,
                                      check_files=False)
        return _key({"scene": dump_scenario_toml(resolved),
                     "special": {"mpi_ranks": overrides.get("mpi_ranks")}})

    def measured(overrides: dict) -> dict:
        k = canonical(overrides)
        if k not in cache:
            if in_process and int(overrides.get("mpi_ranks", 1)) == 1:
                try:
                    cache[k] = run_one(scene_dict, overrides, ladder.quantity, source=source, base_dir=base_dir)
                except Exception as exc:  # a run that cannot be built is a row, not the end of the study
                    if isinstance(exc, LadderError):
                        raise
                    cache[k] = {"status": "error", "message": f"{type(exc).__name__}: {exc}"[:400]}
            else:
                cache[k] = run_isolated(scene_dict, overrides, ladder.quantity, source=source, base_dir=base_dir)
        return cache[k]

    base_canonical = canonical(dict(ladder.set))
    for i, (knob, value, overrides) in enumerate(plan):
        if progress is not None:
            progress(f"[{i + 1}/{len(plan)}] {knob.name} = {value}")
        m = measured(overrides)
        rec = RunRecord(knob=knob.name, key=knob.key, value=value, is_base=canonical(overrides) == base_canonical,
                        mpi_ranks=int(overrides.get("mpi_ranks", 1)))
        for f in ("engine", "status", "wall_s", "step_wall_s", "steps", "newton_iterations", "halvings",
                  "peak_rss_mib", "num_elements", "num_nodes", "quantity", "message"):
            if f in m:
                setattr(rec, f, m[f])
        records.append(rec)
        if progress is not None:
            progress(f"    {rec.status} wall {rec.wall_s:.1f} s, {rec.newton_iterations} Newton, "
                     f"{rec.quantity}")
    if not any(r.is_base for r in records):
        m = measured(dict(ladder.set))
        rec = RunRecord(knob="base", key="", value="", is_base=True)
        for f, v in m.items():
            if hasattr(rec, f):
                setattr(rec, f, v)
        records.append(rec)
    reference, ref_kind, orders = analyse(ladder, records, base_scene)
    result = StudyResult(ladder, records, reference, ref_kind, orders)
    if out_dir is not None:
        result.out_dir = Path(out_dir)
        write_outputs(result, Path(out_dir))
    return result


def reanalyse(study_dir: str | os.PathLike[str], *, ladder_path: str | os.PathLike[str] | None = None) -> StudyResult:
    """Recompute references, errors and orders from a study's ``study.json`` (the measured runs)
    with the current analysis, and rewrite its outputs: no run is repeated."""
    from morphofold.config.loader import scenario_from_dict
    from morphofold.config.toml_io import read_toml_file

    study_dir = Path(study_dir)
    doc = json.loads((study_dir / "study.json").read_text(encoding="utf-8"))
    ladder = load_ladder(ladder_path or doc["ladder"])
    records = [RunRecord(**{k: v for k, v in r.items() if k in RunRecord.__dataclass_fields__}) for r in doc["records"]]
    scene_dict = read_toml_file(ladder.scene, what="scenario file")
    base = scenario_from_dict(apply_overrides(scene_dict, ladder.set), str(ladder.scene),
                              base_dir=str(Path(ladder.scene).resolve().parent), check_files=False)
    reference, ref_kind, orders = analyse(ladder, records, base)
    result = StudyResult(ladder, records, reference, ref_kind, orders, out_dir=study_dir)
    write_outputs(result, study_dir)
    return result


# ---------------------------------------------------------------------------------------------
# docs/accuracy.md


DOCS_BEGIN = "<!-- BEGIN measured (python -m morphofold.study.accuracy --regenerate-docs) -->"
DOCS_END = "<!-- END measured -->"


def regenerate_docs(results_dir: str | os.PathLike[str], docs_path: str | os.PathLike[str],
                    images_dir: str | os.PathLike[str] | None = None) -> Path:
    """Replace the measured part of docs/accuracy.md with the study.md of every study under
    ``results_dir`` (bench/results/accuracy/*), copying their pareto.png into ``images_dir``."""
    results_dir, docs_path = Path(results_dir), Path(docs_path)
    if not sorted(results_dir.glob("*/study.json")):
        raise LadderError(f"{results_dir}: no study (*/study.json) to put into {docs_path}; run "
                          "python bench/accuracy/run_all.py first (bench/results/ is not in git)")
    images = Path(images_dir) if images_dir is not None else docs_path.parent / "images" / "accuracy"
    images.mkdir(parents=True, exist_ok=True)
    parts = [DOCS_BEGIN, ""]
    for doc in sorted(results_dir.glob("*/study.json")):
        reanalyse(doc.parent)  # the tables from the measured runs with the current analysis
    for study in sorted(results_dir.glob("*/study.md")):
        name = study.parent.name
        parts.append(study.read_text(encoding="utf-8").strip())
        png = study.parent / "pareto.png"
        if png.is_file():
            shutil.copyfile(png, images / f"{name}.png")
            rel = os.path.relpath(images / f"{name}.png", docs_path.parent)
            parts += ["", f"![{name}: error against wall time]({rel})"]
        parts.append("")
    parts.append(DOCS_END)
    text = docs_path.read_text(encoding="utf-8") if docs_path.is_file() else f"# Accuracy\n\n{DOCS_BEGIN}\n{DOCS_END}\n"
    if DOCS_BEGIN in text and DOCS_END in text:
        head, rest = text.split(DOCS_BEGIN, 1)
        tail = rest.split(DOCS_END, 1)[1]
        text = head + "\n".join(parts) + tail
    else:
        text = text.rstrip() + "\n\n" + "\n".join(parts) + "\n"
    docs_path.write_text(text, encoding="utf-8")
    return docs_path


def main(argv: list[str] | None = None) -> None:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m morphofold.study.accuracy", description=__doc__.split("\n")[0])
    ap.add_argument("--regenerate-docs", action="store_true",
                    help="rewrite the measured part of docs/accuracy.md from bench/results/accuracy/*/")
    ap.add_argument("--results", default="bench/results/accuracy", help="study folders (for --regenerate-docs)")
    ap.add_argument("--docs", default="docs/accuracy.md")
    a = ap.parse_args(argv)
    if a.regenerate_docs:
        try:
            print(regenerate_docs(a.results, a.docs))
        except LadderError as exc:
            print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
            raise SystemExit(EXIT_INPUT) from None
        return
    ap.print_help()


if __name__ == "__main__":
    main()
