"""The reference of an accuracy study and every run's error against it.

The reference is the analytic value where one exists; otherwise each refinement knob's ladder
gives a Richardson estimate of its limit (order fitted to its three finest runs, else its
``expected_order``), and the reference is the base value plus the sum of the knobs' corrections
(errors of independent discretisation parameters add to leading order). Errors against that
reference therefore include the base's error in the other knobs: a knob's curve flattens where
another knob's error dominates, which is what a user choosing settings needs to see.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morphofold.study.ladder import Ladder
from morphofold.study.richardson import fitted_order, richardson_limit, solved_order
from morphofold.study.runs import RunRecord

__all__ = ["StudyResult", "analyse", "primary_error"]


def primary_error(kind: str, q: dict, ref: dict, primary: str) -> float:
    if not q:
        return math.nan
    if kind == "relative":
        return abs(q[primary] / ref[primary] - 1.0) if ref[primary] != 0 else abs(q[primary])
    keys = [k for k in ref if k != "folds"]
    if q.get("folds") != ref.get("folds") or set(q) != set(ref):
        return math.nan
    return max((abs(q[k] - ref[k]) for k in keys), default=0.0)


@dataclass
class StudyResult:
    ladder: Ladder
    records: list[RunRecord]
    reference: dict  # name -> value
    reference_kind: str  # "analytic" | "richardson"
    orders: dict  # knob name -> {"observed": p from the errors, "richardson": p used, "solved": p the runs give}
    out_dir: Path | None = None

    @property
    def primary(self) -> str:
        for r in self.records:
            if r.quantity:
                return next(iter(r.quantity))
        return ""


def analyse(ladder: Ladder, records: list[RunRecord], scenario) -> tuple[dict, str, dict]:
    from morphofold.study.quantities import ANALYTIC, ERROR_KIND

    base = next((r for r in records if r.is_base and r.quantity), None)
    if base is None:
        raise RuntimeError("the base run failed; no reference")
    primary = next(iter(base.quantity))
    kind = ERROR_KIND[ladder.quantity]
    orders: dict[str, dict] = {}
    knob_limits: dict[str, float] = {}
    if ladder.quantity in ANALYTIC:
        reference = dict(base.quantity)
        reference[primary] = ANALYTIC[ladder.quantity](scenario)
        ref_kind = "analytic"
    else:
        reference = dict(base.quantity)
        ref_kind = "richardson"
        for knob in ladder.knobs:
            runs = [r for r in records if r.knob == knob.name and r.quantity]
            if not knob.refines or len(runs) < 2:
                continue
            if any(set(r.quantity) != set(base.quantity) for r in runs):
                continue  # fold counts differ along the ladder: no limit from it
            hs = np.array([knob.h(r.value) for r in runs])
            order = np.argsort(-hs)
            for name in base.quantity:
                if name == "folds":
                    continue
                qs = np.array([r.quantity[name] for r in runs])[order]
                limit, p = richardson_limit(hs[order], qs, knob.expected_order)
                reference[name] += limit - base.quantity[name]
                if name == primary:
                    orders.setdefault(knob.name, {}).update(richardson=p, solved=solved_order(hs[order], qs))
                    knob_limits[knob.name] = limit
    for r in records:
        r.error = primary_error(kind, r.quantity, reference, primary)
        r.reference = reference[primary]
        if r.knob in knob_limits and r.quantity:
            own = {**reference, primary: knob_limits[r.knob]}
            r.knob_error = primary_error("relative" if kind == "relative" else "max_abs",
                                          {primary: r.quantity[primary]}, {primary: own[primary]}, primary)
    for knob in ladder.knobs:
        runs = [r for r in records if r.knob == knob.name and r.quantity]
        if knob.refines and len(runs) >= 2:
            own = [r.knob_error if math.isfinite(r.knob_error) else r.error for r in runs]
            orders.setdefault(knob.name, {})["observed"] = fitted_order([knob.h(r.value) for r in runs], own)
    return reference, ref_kind, orders
