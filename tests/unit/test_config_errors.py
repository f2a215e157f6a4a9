"""Every bad scenario gives one ScenarioError with a one-line message naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from morphofold.config import ScenarioError, load_scenario, scenario_from_dict
from morphofold.config.loader import format_toml

BASE = """\
[scenario]
name = "t"

[mesh]
outline = "ellipse"
"""


def load_text(tmp_path: Path, text: str, **kw):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    return load_scenario(f, **kw), f


def error_of(tmp_path: Path, text: str, **kw) -> tuple[str, Path]:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(f, **kw)
    message = str(info.value)
    assert "\n" not in message
    assert isinstance(info.value, ValueError)
    return message, f


# (added TOML, expected message after "FILE: ")
CASES = [
    pytest.param(
        "[[mesh.layers]]\nname = 'a'\nthickness_um = 2.0\n[[mesh.layers]]\nname = 'b'\nthickness_um = -1.0\n",
        "key 'mesh.layers[1].thickness_um': must be > 0 (got -1.0)",
        id="negative-thickness",
    ),
    pytest.param(
        "[[materials]]\nyoungs_modulus_pa = 0.0\npoisson_ratio = 0.3\n",
        "key 'materials[0].youngs_modulus_pa': must be > 0 (got 0.0)",
        id="E-zero",
    ),
    pytest.param(
        "[[materials]]\nyoungs_modulus_pa = -5\npoisson_ratio = 0.3\n",
        "key 'materials[0].youngs_modulus_pa': must be > 0 (got -5)",
        id="E-negative",
    ),
    pytest.param(
        "[[materials]]\nyoungs_modulus_pa = 10.0\npoisson_ratio = 0.5\n",
        "key 'materials[0].poisson_ratio': must be < 0.5 (got 0.5)",
        id="nu-half",
    ),
    pytest.param(
        "[[materials]]\nyoungs_modulus_pa = 10.0\npoisson_ratio = -1.0\n",
        "key 'materials[0].poisson_ratio': must be > -1 (got -1.0)",
        id="nu-minus-one",
    ),
    pytest.param(
        "[[materials]]\nyoungs_modulus_pa = '10'\npoisson_ratio = 0.3\n",
        "key 'materials[0].youngs_modulus_pa': must be a number (got '10')",
        id="E-string",
    ),
    pytest.param(
        "[time]\nstep_s = 0.0\n",
        "key 'time.step_s': must be > 0 (got 0.0)",
        id="step-zero",
    ),
    pytest.param(
        "[time]\nstep_h = -0.5\n",
        "key 'time.step_h': must be > 0 (got -0.5 h = -1800.0 s)",
        id="step-negative-hours",
    ),
    pytest.param(
        "[time]\nstart_h = 10.0\nend_h = 5.0\n",
        "key 'time.end_h': must be later than the start (start_h = 10.0 h = 36000 s; got end_h = 5.0 h = 18000 s)",
        id="end-before-start-hours",
    ),
    pytest.param(
        "[time]\nstart_s = 100.0\nend_s = 100.0\n",
        "key 'time.end_s': must be later than the start (start_s = 100.0 s; got end_s = 100.0 s)",
        id="end-equals-start",
    ),
    pytest.param(
        "[time]\nend_s = 600.0\nstep_s = 900.0\n",
        "key 'time.step_s': must be <= end - start = 600 s (got 900.0)",
        id="step-longer-than-span",
    ),
    pytest.param(
        "[time]\nstep_s = 900.0\nstep_h = 0.25\n",
        "key 'time.step_h': give step_s or step_h, not both",
        id="both-units",
    ),
    pytest.param(
        "[output]\ninterval_h = 0\n",
        "key 'output.interval_h': must be > 0 (got 0 h = 0.0 s)",
        id="interval-zero-hours",
    ),
    pytest.param(
        "[time]\nend_h = 0.1\nstep_h = 0.25\n",
        "key 'time.step_h': must be <= end - start = 360 s (got 0.25 h = 900.0 s)",
        id="step-longer-than-span-hours",
    ),
    pytest.param(
        "[time]\nstep_h = 'fast'\n",
        "key 'time.step_h': must be a number (got 'fast')",
        id="hours-not-a-number",
    ),
    pytest.param(
        "[time]\nstep_s = nan\n",
        "key 'time.step_s': must be a finite number (got nan)",
        id="nan",
    ),
    pytest.param(
        "[time]\nstart_s = 0\nend_s = inf\n",
        "key 'time.end_s': must be a finite number (got inf)",
        id="inf",
    ),
    pytest.param(
        "[boundary]\ncircumference_no_bending = 1\n",
        "key 'boundary.circumference_no_bending': must be true or false (got 1)",
        id="bool-as-int",
    ),
    pytest.param(
        "[solver]\nmax_newton_iterations = 2.5\n",
        "key 'solver.max_newton_iterations': must be an integer (got 2.5)",
        id="int-as-float",
    ),
    pytest.param(
        "[solver]\nlinear_solver = 'umfpack'\n",
        "key 'solver.linear_solver': must be one of 'auto', 'superlu', 'qdldl', 'cholespy' or 'pardiso' (got 'umfpack')",
        id="literal",
    ),
    pytest.param(
        "[output]\nfields = ['displacement', 'strain']\n",
        "key 'output.fields[1]': must be one of 'displacement', 'growth_det', 'elastic_strain', "
        "'cauchy_stress', 'von_mises', 'layer' or 'compartment' (got 'strain')",
        id="output-field",
    ),
    pytest.param(
        "[[growth]]\ntype = 'uniform'\nrates_per_h = [0.1, 0.1]\n",
        "key 'growth[0].rates_per_h': must have exactly 3 values (got 2)",
        id="rates-too-short",
    ),
    pytest.param(
        "[[growth]]\ntype = 'uniform'\nrates_per_h = [0.1, 0.1, 0.0, 0.0]\n",
        "key 'growth[0].rates_per_h': must have exactly 3 values (got 4)",
        id="rates-too-long",
    ),
    pytest.param(
        "[[growth]]\ntype = 'spline'\n",
        "key 'growth[0].type': must be one of 'uniform', 'grid', 'ring', 'clone' (got 'spline')",
        id="growth-type",
    ),
    pytest.param(
        "[[growth]]\ntype = 'grid'\n",
        "key 'growth[0].file': give either file (a growth map) or rates_per_h (a constant map), not neither",
        id="growth-grid-file-missing",
    ),
    pytest.param(
        "[[growth]]\ntype = 'grid'\nfile = 'm.txt'\nrates_per_h = [0.1, 0.0, 0.0]\n",
        "key 'growth[0].file': give either file (a growth map) or rates_per_h (a constant map), not both",
        id="growth-grid-file-and-rates",
    ),
    pytest.param(
        "[[growth]]\ntype = 'grid'\nfile = 'm.txt'\nangle_deg = 30\n",
        "key 'growth[0].angle_deg': only with rates_per_h: a map file has its own orientations",
        id="growth-grid-file-and-angle",
    ),
    pytest.param(
        "[[growth]]\nrates_per_h = [0.1, 0.1, 0.0]\n",
        "key 'growth[0].type': required key is missing (one of 'uniform', 'grid', 'ring', 'clone')",
        id="growth-type-missing",
    ),
    pytest.param(
        "[[growth]]\ntype = 'uniform'\nrates_per_h = [0.1, 0.1, 0.0]\nstart_h = 5\nend_h = 2\n",
        "key 'growth[0].end_h': must be later than the start (start_h = 5 h = 18000 s; got end_h = 2 h = 7200 s)",
        id="growth-window",
    ),
    pytest.param(
        "[[growth]]\ntype = 'uniform'\nrates_per_h = [0.1, 0.1, 0.0]\nlayers = ['colummnar']\n",
        "key 'growth[0].layers[0]': unknown layer 'colummnar' (defined: columnar)",
        id="unknown-layer",
    ),
    pytest.param(
        "[[materials]]\ncompartments = ['pouch']\nyoungs_modulus_pa = 10.0\npoisson_ratio = 0.3\n",
        "key 'materials[0].compartments[0]': unknown compartment 'pouch' (defined: tissue)",
        id="unknown-compartment",
    ),
    pytest.param(
        "[[materials]]\nplacements = ['apical']\nyoungs_modulus_pa = 10.0\npoisson_ratio = 0.3\n",
        "key 'materials': no rule gives a material to the basal elements of layer 'columnar' in "
        "compartment 'tissue' (start with a rule without selectors)",
        id="materials-not-covering",
    ),
    pytest.param(
        "[[drag.compartments]]\nname = 'tissue'\n",
        "key 'drag.compartments[0]': give apical_pa_s_per_um or basal_pa_s_per_um (or both)",
        id="drag-override-empty",
    ),
    pytest.param(
        "[drag]\nbasal_pa_s_per_um = -1.0\n",
        "key 'drag.basal_pa_s_per_um': must be >= 0 (got -1.0)",
        id="drag-negative",
    ),
    pytest.param(
        "[[mesh.compartments]]\nname = 'a'\nx_rel_max = 0.6\n[[mesh.compartments]]\nname = 'b'\nx_rel_max = 0.4\n",
        "key 'mesh.compartments[1].x_rel_max': must be > the previous compartment's x_rel_max 0.6 (got 0.4)",
        id="compartments-not-increasing",
    ),
    pytest.param(
        "[[mesh.compartments]]\nname = 'a'\nx_rel_max = 0.6\n",
        "key 'mesh.compartments[0].x_rel_max': the last compartment must end at 1 (got 0.6)",
        id="compartments-not-ending-at-1",
    ),
    pytest.param(
        "[[mesh.layers]]\nname = 'a'\nthickness_um = 1.0\n[[mesh.layers]]\nname = 'a'\nthickness_um = 1.0\n",
        "key 'mesh.layers[1].name': duplicate layer name 'a'",
        id="duplicate-layer",
    ),
    pytest.param(
        "[[mesh.layers]]\nname = '2nd layer'\nthickness_um = 1.0\n",
        "key 'mesh.layers[0].name': must be a name of letters, digits, '_' or '-', starting with a letter (got '2nd layer')",
        id="layer-name",
    ),
    pytest.param(
        "[boundary]\nsymmetry_y_fixed = true\n[[boundary.fixed_nodes]]\nregion = 'basal'\naxes = []\n",
        "key 'boundary.fixed_nodes[0].axes': must have at least 1 item (got 0)",
        id="fixed-axes-empty",
    ),
]


@pytest.mark.parametrize(("extra", "expected"), CASES)
def test_bad_value_message(tmp_path, extra, expected):
    message, f = error_of(tmp_path, BASE + extra)
    assert message == f"{f}: {expected}"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            BASE.replace("outline", "outlin"),
            "key 'mesh': give exactly one of 'outline' (generated mesh) or 'file' (TissueFolding .mesh)",
        ),
        (BASE + "lenght_x_um = 80.0\n", "unknown key 'mesh.lenght_x_um' (did you mean 'length_x_um'?)"),
        (BASE + "[meshh]\n", "unknown key 'meshh' (did you mean 'mesh'?)"),
        (BASE + "[time]\nstep_hr = 1\n", "unknown key 'time.step_hr' (did you mean 'step_h'?)"),
        (
            BASE + "[[growth]]\ntype = 'uniform'\nrates = [0, 0, 0]\n",
            "unknown key 'growth[0].rates' (did you mean 'rates_per_h'?)",
        ),
        (
            BASE + "[[mesh.layers]]\nname = 'a'\nthicknes_um = 1.0\n",
            "unknown key 'mesh.layers[0].thicknes_um' (did you mean 'thickness_um'?)",
        ),
        (BASE + "[analysis]\nzzz = 1\n", "unknown key 'analysis.zzz'"),
        (
            BASE.replace('outline = "ellipse"', 'file = "tissuefolding/meshes/Exp48hr-noPeri_04.mesh"') + "half_domain = true\n",
            "unknown key 'mesh.half_domain' (only for a generated mesh, with 'outline')",
        ),
    ],
    ids=["no-mesh-kind", "misspelt", "section", "time-unit", "prefix", "nested", "no-suggestion", "wrong-mesh-kind"],
)
def test_unknown_key_message(tmp_path, text, expected):
    message, f = error_of(tmp_path, text)
    assert message == f"{f}: {expected}"


def test_mesh_with_both_outline_and_file(tmp_path):
    message, f = error_of(tmp_path, BASE + 'file = "x.mesh"\n')
    assert message == f"{f}: key 'mesh': give exactly one of 'outline' (generated mesh) or 'file' (TissueFolding .mesh), not both"


def test_missing_required_section_and_key(tmp_path):
    message, f = error_of(tmp_path, '[mesh]\noutline = "ellipse"\n')
    assert message == f"{f}: key 'scenario': required section is missing"
    message, f = error_of(tmp_path, BASE + "[[mesh.layers]]\nname = 'a'\n")
    assert message == f"{f}: key 'mesh.layers[0].thickness_um': required key is missing"


def test_wrong_section_type(tmp_path):
    message, f = error_of(tmp_path, 'time = 5\n' + BASE)
    assert message == f"{f}: key 'time': must be a table (got 5)"


def test_first_error_and_count_of_others(tmp_path):
    message, f = error_of(tmp_path, BASE + "[time]\nstep_s = -1.0\n[drag]\napical_pa_s_per_um = -2.0\nbasal_pa_s_per_um = 'x'\n")
    assert message == f"{f}: key 'drag.apical_pa_s_per_um': must be >= 0 (got -2.0) (and 2 more errors)"
    f.write_text(BASE + "[time]\nstep_s = -1.0\n[drag]\napical_pa_s_per_um = -2.0\nbasal_pa_s_per_um = 'x'\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    assert info.value.problems == (
        "key 'drag.apical_pa_s_per_um': must be >= 0 (got -2.0)",
        "key 'drag.basal_pa_s_per_um': must be a number (got 'x')",
        "key 'time.step_s': must be > 0 (got -1.0)",
    )
    assert info.value.key == "drag.apical_pa_s_per_um"


@pytest.mark.parametrize(
    ("text", "where", "what"),
    [
        (
            "[scenario]\nname = 't'\n[mesh]\noutline 'ellipse'\n",
            "line 4, column 9",
            "expected '=' after a key in a key/value pair",
        ),
        ("[scenario]\nname = \"t\n", "line 2, column 10", "illegal character '\\n'"),
        ("[scenario]\nname = 't'\n[scenario]\n", "line 3, column 10", "cannot declare ('scenario',) twice"),
        ("[scenario\n", "line 1, column 10", "expected ']' at the end of a table declaration"),
    ],
    ids=["missing-equals", "unterminated-string", "duplicate-table", "unclosed-header"],
)
def test_toml_syntax_error_has_line_and_column(tmp_path, text, where, what):
    message, f = error_of(tmp_path, text)
    assert message.startswith(f"{f}: TOML syntax error at {where}: ")
    assert message == f"{f}: TOML syntax error at {where}: {what}"


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "absent.toml")
    assert str(info.value) == f"{tmp_path / 'absent.toml'}: scenario file not found"


def test_not_utf8(tmp_path):
    f = tmp_path / "bin.toml"
    f.write_bytes(b"\xff\xfe[scenario]\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(f)
    assert str(info.value).startswith(f"{f}: not a UTF-8 text file")


def test_missing_data_file_names_key_and_path(tmp_path, data_dir):
    text = BASE.replace('outline = "ellipse"', 'file = "tissuefolding/meshes/NoSuch.mesh"')
    message, f = error_of(tmp_path, text, data_dir=data_dir)
    assert message.startswith(f"{f}: key 'mesh.file': data file not found: 'tissuefolding/meshes/NoSuch.mesh' "
                              f"(searched {data_dir.resolve()}")
    text = BASE.replace('"ellipse"', '"tissuefolding/outlines/NoOutline"')
    message, f = error_of(tmp_path, text, data_dir=data_dir)
    assert message.startswith(f"{f}: key 'mesh.outline': data file not found: 'tissuefolding/outlines/NoOutline'")


def test_data_file_found_in_the_data_dir(tmp_path, data_dir):
    text = BASE.replace('"ellipse"', '"tissuefolding/outlines/48hrDiscOutline"')
    s, _ = load_text(tmp_path, text, data_dir=data_dir)
    assert s.data_path(s.mesh.outline) == (data_dir / "tissuefolding/outlines/48hrDiscOutline").resolve()


def test_data_dir_that_does_not_exist(tmp_path):
    message, f = error_of(tmp_path, BASE, data_dir=tmp_path / "nope")
    assert message == f"{f}: data directory not found: '{tmp_path / 'nope'}'"
    message, f = error_of(tmp_path, BASE.replace('name = "t"', 'name = "t"\ndata_dir = "nope"'))
    assert message == f"{f}: key 'scenario.data_dir': data directory not found: 'nope' ({tmp_path / 'nope'})"


def test_dict_source_name_and_non_dict():
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict({"scenario": {"name": ""}, "mesh": {"outline": "ellipse"}}, "sweep[3]")
    assert str(info.value) == "sweep[3]: key 'scenario.name': must not be empty (got '')"
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict([1, 2], "x")  # type: ignore[arg-type]
    assert str(info.value) == "x: a scenario must be a table of sections (got [1, 2])"


def test_format_toml_writes_loadable_text(tmp_path):
    d = {"scenario": {"name": 'quote " and \\ back'},
         "mesh": {"outline": "ellipse", "layers": [{"name": "a", "thickness_um": 3.0}]}}
    s, _ = load_text(tmp_path, format_toml(d))
    assert s.scenario.name == 'quote " and \\ back' and s.mesh.layers[0].thickness_um == 3.0


def test_a_constant_grid_map_grows_as_the_same_map_read_from_a_file(tmp_path):
    """``rates_per_h`` without ``file``: the constant map that file would hold (the control grid
    makes the pattern), element by element the same rates and orientations."""
    import numpy as np

    from morphofold.growth.base import GrowthContext
    from morphofold.growth.gridmap import GrowthMap, write_growth_map
    from morphofold.simulation.setup import build_mesh, build_problem

    write_growth_map(GrowthMap.constant((-0.3, 0.1, 0.0), 20.0, (2, 2)), tmp_path / "const.txt")
    common = (BASE + "\n[[growth]]\ntype = 'grid'\npositions = 'pinned'\n"
              "control = [[1.0, 0.5], [0.0, 2.0]]\n")
    inline, _ = load_text(tmp_path, common + "rates_per_h = [-0.3, 0.1, 0.0]\nangle_deg = 20.0\n")
    from_file, _ = load_text(tmp_path, common + "file = 'const.txt'\n", data_dir=tmp_path)
    rates = []
    for scene in (inline, from_file):
        problem = build_problem(scene, build_mesh(scene, data_dir=tmp_path))
        mesh, source = problem.mesh, problem.growth_sources[0]
        centres = problem.growth.element_centres_relative(mesh.positions_um)
        planar = source.growth(GrowthContext(0.0, 900.0, mesh.num_elements, centres, pinned_centres_rel=centres))
        rates.append((np.asarray(planar.rates_per_s), np.broadcast_to(planar.orientation_rad, (mesh.num_elements,))))
    assert np.ptp(rates[0][0][:, 0]) > 1e-5  # the control grid makes a pattern
    np.testing.assert_allclose(rates[0][0], rates[1][0], rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(rates[0][1], rates[1][1], rtol=0.0, atol=1e-12)
