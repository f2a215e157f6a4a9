"""Import a TissueFolding model input (morphogenesis_36h.modelinput) and run it.

What `morphofold import-tissuefolding` does, from Python: the .modelinput is read from
DATA/tissuefolding/modelinputs (in place, never copied) and mapped onto a scenario
(morphofold.io.tissuefolding_modelinput.convert_modelinput), on TissueFolding's 48 h mesh
Exp48hr-noPeri_04.mesh (its MeshFile names a path on the author's machine): explicit ECM with
remodelling, actin, adhesion, node collapse, three pinned growth maps (the two z-only maps of
the lateral ECM act on nothing, as in TissueFolding), its 10 h at 900 s steps (41 steps: t <= 10 h).
The demo writes the imported scenario to OUT/imported.toml (options not mapped are listed in
its header) and runs it. Numbers: apical_area_ratio (end / start), bowl_depth_um (midline),
unmapped_warnings (the import's warnings).

Run time here (bench/run_demos.py, shared 2-core machine): full 10 s, --small (2 steps) 8 s.
Pictures in OUT/pictures/: tissue_final.png, tissue_timeline.png, tissue_NNNNNN.png per frame;
tissue_at_{0,5,10}.00h.png, indentation_at_*.png, strain_at_*.png, kymograph.png, summary.png.
"""

import sys

from morphofold.datadir import resolve_data_path
from morphofold.demos import apical_area_um2, demo_options, midline_fold, print_result, run_demo_scene, run_ends
from morphofold.io.tissuefolding_modelinput import convert_modelinput, write_scenario_toml

MODELINPUT = "tissuefolding/modelinputs/morphogenesis_36h.modelinput"
MESH = "tissuefolding/meshes/Exp48hr-noPeri_04.mesh"


def main(argv=None):
    opts = demo_options("tissuefolding_import", __doc__, argv)
    path = resolve_data_path(MODELINPUT, opts.data_dir)
    raw, warnings = convert_modelinput(path, mesh_file=MESH, data_dir=opts.data_dir)
    result = run_demo_scene(opts, raw=raw, source=str(path), small={"time.end_s": 1800.0},
                            figure_times_h=(0.0, 5.0, 10.0))
    header = "\n".join([f"Imported by demos/tissuefolding_import.py from {path.name}.", *warnings])
    write_scenario_toml(raw, result.out_dir / "imported.toml", comment=header)
    ends = run_ends(result.out_dir)
    result.numbers.update(
        apical_area_ratio=apical_area_um2(ends.mesh, ends.last_um) / apical_area_um2(ends.mesh, ends.first_um),
        bowl_depth_um=midline_fold(ends.mesh, ends.last_um)[0], unmapped_warnings=float(len(warnings)))
    print(f"imported scenario: {result.out_dir / 'imported.toml'}")
    print_result(result)
    return result


if __name__ == "__main__":
    main(sys.argv[1:])
