"""Fit the growth that puts two folds where they are: six stripe rates recovered from uniform growth.

Scene demos/fit_fold_positions.toml: a 60 x 12 µm strip in six stripes along DV; the truth has
the apical actin of stripes s1 and s4 constricting (-40 %/h), which sinks them into two folds
(section 3.1 at 3 µm) at r = 0.254 and 0.747. The demo runs the truth (OUT/truth), measures its
folds, then `morphofold fit`s the six rates (OUT/fit) from uniform constriction (-13.3 %/h in
every stripe) to the truth's final positions after rigid alignment plus its fold positions
(soft measure, weight 10), with the exact adjoint gradients of morphofold.sensitivity, and runs
the fitted scene (OUT/fitted). Numbers: grid_relative_l2_error (|v - v_true| / |v_true| of the
six rates; measured 5.9e-5, small 1.9e-4), fold_x_error_um (largest |x_fit - x_true| of the detected folds)
against element_side_um (3 µm), iterations, runs.

Run time here (shared 2-core machine, load ~17): full (20 steps of 0.5 h, up to 40 iterations)
178 s; --small (10 steps of 1 h, up to 25 iterations) 109 s.
Pictures in OUT/: fit/convergence.png (J, projected gradient, parameter error per iteration),
fit/growth_map.png (true and fitted actin growth and their difference), profiles.png (apical
midline of the truth, the uniform start and the fit).
"""

import sys
import time
from pathlib import Path

import numpy as np

from morphofold.demos import DemoResult, demo_options, print_result, scenario_with_overrides, scene_dict

SMALL = {"time.step_h": 1.0, "fit.optimizer.maxiter": 25}
THRESHOLD_UM = 3.0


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
    raw, path = scene_dict(opts.name)
    out = opts.out.absolute()
    overrides = SMALL if opts.small else {}
    truth_scene = scenario_with_overrides(raw, overrides, source=str(path), base_dir=path.parent, data_dir=opts.data_dir)
    fit = truth_scene.fit
    truth = {p.key: p.truth for p in fit.parameters}
    start = {p.key: p.initial for p in fit.parameters}

    run_to_directory(with_parameters(truth_scene, truth), out / "truth", overwrite=True, data_dir=opts.data_dir)
    run_to_directory(with_parameters(truth_scene, start), out / "uniform", overwrite=True, data_dir=opts.data_dir)
    folds_true = detected_folds(out / "truth")
    if len(folds_true) != 2:
        raise RuntimeError(f"the truth run has {len(folds_true)} folds at the midline, not 2")
    observed = ",".join(f"{f.relative_position!r}" for f in folds_true)

    objective = f"positions:{out / 'truth'} + folds:{observed};weight=10"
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
