"""Fit the growth map that puts two folds where they are: a 9 x 2 control grid recovered from uniform growth.

Scene demos/fit_fold_positions.toml: a 60 x 12 µm strip (half domain, 172 prisms) whose apical
actin grows by a grid map (a constant -60 %/h along x, read at positions pinned at the
start) times a 9 x 2 control grid
(rows every 1/8 of the relative x, columns at relative y = 0 and 1, bilinear): the fitted
parameters growth[0].control[a,b]. The truth (1 at rows 2 and 6, x = 1/4 and 3/4, 0 elsewhere)
sinks two constricting bands into two folds (section 3.1 at 3 µm). The demo runs the truth
(OUT/truth), measures its folds, then `morphofold fit`s the 18 control values (OUT/fit) from
uniform control (2/9 everywhere, the truth's mean) to the truth's final positions after rigid
alignment plus its fold positions (soft measure, weight 1), with the exact adjoint gradients of
morphofold.sensitivity, and runs the fitted scene (OUT/fitted). Numbers: grid_relative_l2_error
(|c - c_true| / |c_true| of the 18 control values), fold_x_error_um (largest |x_fit - x_true| of
the detected folds) against element_side_um (3 µm), iterations, runs.

Run time here (shared 2-core machine, load ~2-3): full (20 steps of 0.5 h, up to 40 iterations)
about 3.5 min; --small (5 steps of 2 h, up to 20 iterations) about 50 s.
Pictures in OUT/: fit/convergence.png (J, projected gradient, control-grid error per iteration),
fit/growth_map.png (true and fitted actin growth of the map times the control grid, their
difference, and the control values along x), profiles.png (apical midline of the truth, the
uniform start and the fit).
"""

import sys
import time
from pathlib import Path

import numpy as np

from morphofold.demos import DemoResult, demo_options, print_result, scenario_with_overrides, scene_dict

SMALL = {"time.step_h": 2.0, "fit.optimizer.maxiter": 20}
THRESHOLD_UM = 3.0
#: the actin map's rates (1/h) along the local x, y, z of angle 0: constant, so that the control
#: grid alone makes the pattern
ACTIN_MAP_RATES_PER_H = (-0.6, 0.0, 0.0)
#: weight of the fold-position term against the aligned positions (µm²): the soft measure lies
#: ~0.01 of the DV length from the detector at the truth, a bias that this weight scales
FOLD_WEIGHT = 1.0


def demo_scene(out: Path, *, small: bool, data_dir=None, overrides=None):
    """(raw TOML, path, overrides, the validated scene) of the demo (``out`` is where the demo
    writes; the scene itself reads no file: its map is constant)."""
    raw, path = scene_dict(Path(__file__).stem)
    assert raw["growth"][0]["type"] == "grid" and tuple(raw["growth"][0]["rates_per_h"]) == ACTIN_MAP_RATES_PER_H
    every = {**(SMALL if small else {}), **(overrides or {})}
    scene = scenario_with_overrides(raw, every, source=str(path), base_dir=path.parent, data_dir=data_dir)
    return raw, path, every, scene


def detected_folds(run_dir: Path):
    """The folds (section 3.1 at 3 µm) reaching the midline in the last frame of a run."""
    from morphofold.analysis.run import analyze_run, open_run

    last = float(open_run(run_dir).times_h[-1])
    return analyze_run(run_dir, times_h=[last], threshold_um=THRESHOLD_UM).times[-1].folds


def profiles_picture(path: Path, runs: dict[str, Path]) -> Path:
    """The apical midline (x, z) of the last frame of each run."""
    from morphofold.analysis.run import open_run
    from morphofold.fitting.midline import midline_map
    from morphofold.fitting.specs import _run_frame
    from morphofold.io.atomic import atomic_write_bytes
    from morphofold.plot.common import new_figure

    fig = new_figure(7.0, 3.0)
    ax = fig.add_subplot(1, 1, 1)
    for (label, run_dir), style in zip(runs.items(), ("k-", "C1--", "C0:")):
        positions, _ = _run_frame(run_dir, None)
        p = midline_map(open_run(run_dir).mesh).points(positions)
        ax.plot(p[:, 0], p[:, 2], style, lw=2, label=label)
    ax.set(xlabel="x (µm, DV)", ylabel="apical z (µm)", title="apical midline at the end")
    ax.legend()
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())
    return path


def main(argv=None) -> DemoResult:
    from morphofold.fitting.session import fit_scene
    from morphofold.sensitivity import with_parameters
    from morphofold.simulation.runner import run_to_directory

    started = time.perf_counter()
    opts = demo_options(Path(__file__).stem, __doc__, argv)
    out = opts.out.absolute()
    raw, path, overrides, truth_scene = demo_scene(out, small=opts.small, data_dir=opts.data_dir)
    fit = truth_scene.fit
    truth = {p.key: p.truth for p in fit.parameters}
    start = {p.key: p.initial for p in fit.parameters}

    run_to_directory(with_parameters(truth_scene, truth), out / "truth", overwrite=True, data_dir=opts.data_dir)
    run_to_directory(with_parameters(truth_scene, start), out / "uniform", overwrite=True, data_dir=opts.data_dir)
    folds_true = detected_folds(out / "truth")
    if len(folds_true) != 2:
        raise RuntimeError(f"the truth run has {len(folds_true)} folds at the midline, not 2")
    observed = ",".join(f"{f.relative_position!r}" for f in folds_true)

    objective = f"positions:{out / 'truth'} + folds:{observed};weight={FOLD_WEIGHT:g}"
    scene = scenario_with_overrides(raw, {**overrides, "fit.objective": objective}, source=str(path),
                                    base_dir=path.parent, data_dir=opts.data_dir)

    def line(row):
        print(f"iteration {row.iteration:3d}  J = {row.objective:.6e}  |pg| = {row.projected_gradient:.2e}  "
              f"runs {row.evaluations}", flush=True)

    result, written = fit_scene(scene, out / "fit", source=str(path), overwrite=True, data_dir=opts.data_dir,
                                base_dir=out, on_iteration=line)
    run_to_directory(with_parameters(truth_scene, result.values), out / "fitted", overwrite=True, data_dir=opts.data_dir)
    folds_fit = detected_folds(out / "fitted")

    keys = fit.keys
    v_true = np.array([truth[k] for k in keys])
    v_fit = np.array([result.values[k] for k in keys])
    numbers = {
        "grid_relative_l2_error": float(np.linalg.norm(v_fit - v_true) / np.linalg.norm(v_true)),
        "start_relative_l2_error": float(np.linalg.norm(np.array([start[k] for k in keys]) - v_true)
                                         / np.linalg.norm(v_true)),
        "folds_true": float(len(folds_true)),
        "folds_fitted": float(len(folds_fit)),
        "fold_x_error_um": (float(max(abs(a.x_um - b.x_um) for a, b in zip(folds_fit, folds_true)))
                            if len(folds_fit) == len(folds_true) else float("inf")),
        "element_side_um": float(scene.mesh.target_side_um),
        "iterations": float(len(result.rows) - 1),
        "runs": float(result.evaluations),
        "objective": result.objective,
    }
    for k, (f_t, f_f) in enumerate(zip(folds_true, folds_fit)):
        numbers[f"fold{k}_r_true"] = f_t.relative_position
        numbers[f"fold{k}_r_fitted"] = f_f.relative_position
    pictures = [p for p in written if p.suffix == ".png"]
    pictures.append(profiles_picture(out / "profiles.png", {"truth": out / "truth", "uniform start": out / "uniform",
                                                             "fitted": out / "fitted"}))
    demo = DemoResult(name=opts.name, out_dir=out, pictures=pictures, wall_s=time.perf_counter() - started,
                      numbers=numbers)
    print_result(demo)
    return demo


if __name__ == "__main__":
    main(sys.argv[1:])
