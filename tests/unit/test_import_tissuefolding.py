"""Importing TissueFolding .modelinput files: parse structure, mapped values, unmapped warning."""

from __future__ import annotations

import math
import os
import tomllib

import pytest

from morphofold.config import FileMesh, ScenarioError, load_scenario, scenario_from_dict
from morphofold.config.schema.tissuefolding_compat import TISSUEFOLDING_COMPATIBLE
from morphofold.io.tissuefolding import (
    UNIFORM_GROWTH_TYPE,
    ModelInputError,
    convert_modelinput,
    parse_modelinput,
    write_scenario_toml,
)

NAMES = ["morphogenesis_36h", "paperversion_full_options", "pipette"]


@pytest.fixture(scope="module")
def modelinputs():
    from morphofold.datadir import find_data_dir

    root = find_data_dir()
    assert root is not None
    return root / "tissuefolding" / "modelinputs"


def unmapped_warning(warnings: list[str]) -> str:
    found = [w for w in warnings if "not mapped" in w]
    assert len(found) == 1, warnings  # ONE string lists every unmapped option
    return found[0]


# ---------------------------------------------------------------------------------------------
# Parsing


def test_parse_sections_entries_and_line_numbers(tf_data):
    m = parse_modelinput(tf_data / "modelinputs" / "morphogenesis_36h.modelinput")
    names = [s.name for s in m.sections]
    assert names[:4] == ["InputMeshParameters", "TimeParameters", "SaveOptions", "NodeBindingOptions"]
    assert "NodeCollapseOptions" in names
    step = m.section("TimeParameters").get("TimeStep")
    assert (step.key, step.name, step.annotation, step.values, step.line) == ("TimeStep(sec)", "TimeStep", "sec", ("900",), 8)
    # Several keys on one line, including the Noise that belongs to the moduli.
    phys = m.section("PysicalProperties")
    line = [e for e in phys.entries if e.line == phys.get("YoungsModulusApical").line]
    assert [e.name for e in line] == ["YoungsModulusApical", "YoungsModulusBasal", "YoungsModulusMid", "Noise"]
    assert [e.float() for e in line] == [100.0, 25.0, 25.0, 0.0]
    # Repeated growth-function blocks.
    growth = m.section("GrowthOptions")
    assert growth.get("NumberofGrowthFunctions").int() == 5 == len(growth.blocks)
    assert [b.get("Filename").string() for b in growth.blocks][:2] == ["../GrowthMaps/Growth48-64hr",
                                                                       "../GrowthMaps/Growth64-80hr"]
    assert growth.get("PinningUpdateTimes").annotation == "number-times(sec)"


def test_parse_values_continued_on_the_next_line(tf_data):
    m = parse_modelinput(tf_data / "modelinputs" / "paperversion_full_options.modelinput")
    clone = m.section("MutationOptions").get("cloneInformation")
    assert clone.values == ("2.05", "1.5", "5", "0", "2.0")
    assert clone.annotation.startswith("double-relativeX") and clone.annotation.endswith("growthFoldIncrease")
    uniform = [b for b in m.section("GrowthOptions").blocks if b.get("GrowthFunctionType").int() == UNIFORM_GROWTH_TYPE]
    assert len(uniform) == 2 and uniform[0].get("MaxValue").floats(3) == (0.01444, 0.01444, 0.0)
    assert len(m.section("MyosinOptions").blocks) == 3


@pytest.mark.parametrize(
    ("text", "line", "what"),
    [
        ("TimeParameters:\n  TimeStep(sec): 900\nstray text\n", 3, "expected a section header"),
        ("  TimeStep(sec): 900\n", 1, "entry before the first section header"),
        ("TimeParameters:\n  900\n", 2, "value '900' without a key"),
        ("A:\n  x: 1\nA:\n  y: 2\n", 3, "section A repeated (first at line 1)"),
        (
            "GrowthOptions:\n  NumberofGrowthFunctions(int): 2\n  GrowthFunctionType(int-seeDocumentation): 1\n",
            2,
            "says 2 growth functions but 1 GrowthFunctionType blocks follow",
        ),
    ],
)
def test_parse_errors_name_file_and_line(tmp_path, text, line, what):
    f = tmp_path / "bad.modelinput"
    f.write_text(text)
    with pytest.raises(ModelInputError) as info:
        parse_modelinput(f)
    assert str(info.value).startswith(f"{f}:{line}: ")
    assert what in str(info.value)


def test_bad_number_names_the_line(tmp_path):
    f = tmp_path / "bad.modelinput"
    f.write_text("InputMeshParameters:\n  MeshInputMode(int-seeDocumentation): 4\n  MeshFile(full-path): x.mesh\n"
                 "TimeParameters:\n  TimeStep(sec): fast\n  SimulationLength(sec): 10\n")
    with pytest.raises(ModelInputError) as info:
        convert_modelinput(f)
    assert str(info.value) == f"{f}:5: TimeStep(sec): not a number: 'fast'"


# ---------------------------------------------------------------------------------------------
# Conversion of the three shipped files


@pytest.mark.parametrize("name", NAMES)
def test_converted_scenario_validates(modelinputs, name):
    d, warnings = convert_modelinput(modelinputs / f"{name}.modelinput")
    s = scenario_from_dict(d, name, check_files=False)
    assert isinstance(s.mesh, FileMesh) and s.scenario.name == name
    assert all(isinstance(w, str) and "\n" not in w for w in warnings)
    unmapped_warning(warnings)


@pytest.mark.parametrize("name", NAMES)
def test_mapped_values_equal_the_files_numbers(modelinputs, name):
    path = modelinputs / f"{name}.modelinput"
    m = parse_modelinput(path)
    d, _ = convert_modelinput(path)
    s = scenario_from_dict(d, name, check_files=False)

    phys = m.section("PysicalProperties")

    def modulus(placement):
        rules = [r for r in s.materials if r.matches(layer="columnar", compartment="tissue", placement=placement)]
        return rules[-1].youngs_modulus_pa, rules[-1].poisson_ratio

    nu = phys.get("PoissonsRatio").float()
    assert modulus("apical") == (phys.get("YoungsModulusApical").float(), nu)
    assert modulus("basal") == (phys.get("YoungsModulusBasal").float(), nu)
    assert modulus("middle") == (phys.get("YoungsModulusMid").float(), nu)

    visc = m.section("ExternalViscositySetup")
    assert s.drag.apical_pa_s_per_um == visc.get("DiscProperApicalExternalViscosity").float()
    assert s.drag.basal_pa_s_per_um == visc.get("DiscProperBasalExternalViscosity").float()

    t = m.section("TimeParameters")
    assert s.time.step_s == t.get("TimeStep").float()
    assert s.time.start_s == 0.0
    length = t.get("SimulationLength").float()
    # TissueFolding steps while t <= SimulationLength: one step more than length / step
    assert s.time.end_s == (math.floor(length / s.time.step_s + 1e-9) + 1) * s.time.step_s

    sym = m.section("InputMeshParameters").get("symmetricInY").bool()
    assert s.mesh.symmetric_y is sym and s.boundary.symmetry_y_fixed is sym

    binding = m.section("NodeBindingOptions")
    expected_bind = binding.get("bindCircumferenceXYToBasal").bool() if binding else False
    assert s.boundary.circumference_no_bending is expected_bind

    save = m.section("SaveOptions")
    assert s.output.interval_s == save.get("DataSaveInterval").float()
    assert s.output.pictures is save.get("SaveImages").bool()


def test_morphogenesis_36h_numbers(modelinputs):
    d, warnings = convert_modelinput(modelinputs / "morphogenesis_36h.modelinput")
    assert d["materials"] == [
        {"youngs_modulus_pa": 25.0, "poisson_ratio": 0.29},
        {"placements": ["basal"], "youngs_modulus_pa": 25.0, "poisson_ratio": 0.29},
        {"placements": ["apical"], "youngs_modulus_pa": 100.0, "poisson_ratio": 0.29},
    ]
    assert d["drag"] == {"apical_pa_s_per_um": 16000.0, "basal_pa_s_per_um": 10.0}
    assert d["time"] == {"start_s": 0.0, "end_s": 36900.0, "step_s": 900.0}  # 41 steps: t <= 36000 s
    assert d["boundary"] == {"symmetry_y_fixed": True, "circumference_no_bending": True}
    assert d["contact"] == {"packing": True, "adhesion": True, "collapse": True}  # exactly what it switches on
    # The three columnar grid maps (the actin row is part of the columnar layer and grows with it);
    # the two z-only maps of the lateral ECM act on nothing, as in TissueFolding (no lateral ECM).
    pinned = {"interpolation": "linear", "positions": "pinned", "pin_times_s": [57600.0, 115200.0]}
    columnar = {**pinned, "layers": ["columnar", "apical_actin"]}
    lateral = {**pinned, "layers": ["lateral_ecm"]}
    maps = "tissuefolding/growth_maps/"
    assert d["growth"] == [
        {"type": "grid", "file": maps + "Growth48-64hr", "start_s": 10.0, "end_s": 57600.0, **columnar},
        {"type": "grid", "file": maps + "Growth64-80hr", "start_s": 57600.0, "end_s": 115200.0, **columnar},
        {"type": "grid", "file": maps + "Growth80-96hr", "start_s": 115200.0, "end_s": 172800.0, **columnar},
    ]
    assert d["ecm"]["lateral"] is False and lateral["layers"] == ["lateral_ecm"]
    assert d["tissuefolding_compat"] == TISSUEFOLDING_COMPATIBLE


def test_morphogenesis_36h_warning_lists_the_unmapped_options(modelinputs):
    _, warnings = convert_modelinput(modelinputs / "morphogenesis_36h.modelinput")
    w = unmapped_warning(warnings)
    # The columnar grid maps are mapped, and the grid options; the z-only maps of the lateral ECM
    # are listed: TissueFolding marks no element lateral ECM, so they act on nothing.
    for name in ("Growth48-64hr", "Growth64-80hr", "Growth80-96hr"):
        assert f"../GrowthMaps/{name} " not in w and f"../GrowthMaps/{name};" not in w
    for name in ("Growth48-64hr-zOnly", "Growth64-96hr-zOnly"):
        assert f"../GrowthMaps/{name}" in w
    assert w.count("its layers (lateral_ecm) are not in this mesh") == 2
    assert any("AddLateralECM absent: ecm.lateral = false" in x for x in warnings)
    # Nothing mapped is only approximated: linear grid maps (cases C and F's corner rules) and the
    # moduli of the cell rows on the ECM (by placement in the cell layer, with YoungsModulusMid =
    # -Basal as in cases D and F) are TissueFolding's.
    assert not any("only approximated" in x for x in warnings)
    assert "GridGrowthsInterpolationType" not in w and "PinningUpdateTimes" not in w
    # Explicit ECM and actin are mapped: [ecm], [actin].
    assert "ThereIsExplicitECM" not in w and "ECMColumnarYoungsModulus" not in w and "ThereIsExplicitActin" not in w
    # Adhesion and node collapse are mapped to [contact].
    assert "ThereIsAdhesion" not in w and "CollapseNodesOnAdhesion" not in w and "ThereIsNodeCollapse" not in w
    assert "ImagesSaveDirectory(relative_path_to_od) = ./ScreenShots/" in w
    # Mapped options are not listed as unmapped.
    for mapped in ("TimeStep", "YoungsModulusApical", "DiscProperApicalExternalViscosity", "bindCircumferenceXYToBasal",
                   "DataSaveInterval"):
        assert mapped not in w


def test_every_option_is_mapped_or_listed(modelinputs):
    """Never silently dropped: each entry of each file is a mapped key or appears in a warning."""
    mapped_names = {
        "MeshInputMode", "MeshFile", "symmetricInX", "symmetricInY", "TimeStep", "SimulationLength",
        "SaveImages", "SaveData", "DataSaveInterval", "ImageSaveInterval", "bindCircumferenceXYToBasal",
        "YoungsModulusApical", "YoungsModulusBasal", "YoungsModulusMid", "PoissonsRatio", "Noise",
        "ApicalViscosity", "BasalViscosity", "MidLineViscosity", "ExtendToWholeTissue",
        "DiscProperApicalExternalViscosity", "DiscProperBasalExternalViscosity",
        "PeripodialMembraneApicalExternalViscosity", "PeripodialMembraneBasalExternalViscosity",
        "LinkerZoneApicalExternalViscosity", "LinkerZoneBasalExternalViscosity",
        "NumberofGrowthFunctions", "FixingViscosity", "ApicSurfaceFix", "FixApicalExtVisc", "BasalSurfaceFix",
        "FixBasalExtVisc", "CircumferenceFix", "FixCircWithExtVisc", "ApicCircumFix", "FixApicCircWithExtVisc",
        "BasalCircumFix", "FixBasalCircWithExtVisc", "LinkerApicCircumFix", "FixLinkerApicCircWithExtVisc",
        "LinkerBasalCircumFix", "FixLinkerBasalCircWithExtVisc", "NotumFix", "FixNotumExtVisc",
        "ThereIsExplicitECM", "ECMRemodellingHalfLife", "ECMColumnarYoungsModulus", "ECMPeripodialYoungsModulus",
        "AddLateralECM", "ThereIsExplicitActin", "ThereIsAdhesion", "CollapseNodesOnAdhesion", "ThereIsNodeCollapse",
    }
    for name in NAMES:
        m = parse_modelinput(modelinputs / f"{name}.modelinput")
        _, warnings = convert_modelinput(modelinputs / f"{name}.modelinput")
        text = " ".join(warnings)
        for section in m.sections:
            if section.name == "GrowthOptions":
                continue  # blocks checked in the growth tests
            for e in section.all_entries():
                if e.name not in mapped_names:
                    assert e.text() in text, (name, e.key)


def test_paperversion_growth_functions_and_time(modelinputs):
    d, warnings = convert_modelinput(modelinputs / "paperversion_full_options.modelinput")
    # Its two uniform (type 1) functions apply to no tissue or never start, so does its ring, one
    # grid map never starts and one applies to nothing: listed, not mapped. The two other grid
    # maps are mapped with the author's file paths (warned: not in the data directory).
    assert [(g["type"], g["start_s"], g["end_s"]) for g in d["growth"]] == [("grid", 57600.0, 115200.0),
                                                                            ("grid", 115200.0, 172800.0)]
    assert d["growth"][0]["file"].endswith("Growth_56-88hr_1_0_1_0_2")
    assert sum("Growth_56-88hr_1_0_1_0_2' is neither beside the modelinput" in x for x in warnings) == 1
    w = unmapped_warning(warnings)
    assert "growth function 1 (line 105, type 1 uniform, ApplyTo* all 0: applies to no tissue)" in w
    assert "MaxValue(fractionPerHour-DV,AP,AB) = 0.01444 0.01444 0.0" in w
    assert "growth function 7 (line 169, type 1 uniform, FinalTime not after InitialTime: never active)" in w
    assert "growth function 2 (line 115, type 2 ring, FinalTime not after InitialTime: never active)" in w
    assert "growth function 3 (line 128, type 3 grid map, FinalTime not after InitialTime: never active)" in w
    assert "growth function 6 (line 159, type 3 grid map, ApplyTo* all 0: applies to no tissue)" in w
    # its clone's relative centre (2.05, 1.5) lies outside the tissue: listed
    assert "cloneInformation" in w
    # SimulationLength 0: TissueFolding takes the one step at t = 0 <= 0.
    assert d["time"] == {"start_s": 0.0, "end_s": 2.0, "step_s": 2.0}
    # Everything else of this everything-file is listed.
    for option in ("bindEllipses(bool,nFunctions) = 1 2", "StretcherAttached(bool) = 0", "numberOfClones(int) = 1",
                   "LateralECMThickness(microns) = 0.2", "PipetteAspitarionActive(bool) = 0",
                   "MarkerEllipseXCenters(fractionOfTissueSize) = -0.1 0.35"):
        assert option in w


def test_uniform_growth_is_mapped(tmp_path, modelinputs):
    text = (modelinputs / "paperversion_full_options.modelinput").read_text()
    # Turn the paper version's first uniform function on for the columnar layer.
    block_start = text.index("GrowthFunctionType(int-seeDocumentation): 1")
    head, tail = text[:block_start], text[block_start:]
    tail = tail.replace("ApplyToColumnarLayer(bool): 0", "ApplyToColumnarLayer(bool): 1", 1)
    tail = tail.replace("Angle(degrees): 0", "Angle(degrees): 30", 1)
    f = tmp_path / "uniform.modelinput"
    f.write_text(head + tail)
    d, warnings = convert_modelinput(f)
    assert d["growth"][:1] == [
        {
            "type": "uniform",
            "rates_per_h": [0.01444, 0.01444, 0.0],
            "angle_deg": 30.0,
            "start_s": 0.0,
            "end_s": 36000.0,
            "layers": ["columnar"],
        }
    ]
    s = scenario_from_dict(d, check_files=False)
    assert s.growth[0].rates_per_h == (0.01444, 0.01444, 0.0) and s.growth[0].end_s == 36000.0
    assert "growth function 1 " not in unmapped_warning(warnings)


def test_growth_time_in_hours_and_rates_per_second(tmp_path):
    f = tmp_path / "h.modelinput"
    f.write_text(
        "InputMeshParameters:\n  MeshInputMode(int-seeDocumentation): 4\n  MeshFile(full-path): a.mesh\n"
        "  symmetricInY(bool): 0\n"
        "TimeParameters:\n  TimeStep(sec): 600\n  SimulationLength(hour): 2\n"
        "GrowthOptions:\n  NumberofGrowthFunctions(int): 1\n"
        "  GrowthFunctionType(int-seeDocumentation): 1\n  InitialTime(hour): 0.5\n  FinalTime(hour): 1.5\n"
        "  ApplyToColumnarLayer(bool): 1\n  ApplyToBasalECM(bool): 1\n"
        "  MaxValue(fractionPerSec-DV,AP,AB): 0.0001 0.0002 0\n  Angle(degrees): 0\n"
    )
    d, warnings = convert_modelinput(f)
    assert d["time"] == {"start_s": 0.0, "end_s": 7800.0, "step_s": 600.0}  # t <= 2 h: 13 steps
    g = d["growth"][0]
    assert (g["start_s"], g["end_s"]) == (1800.0, 5400.0)
    assert g["rates_per_h"] == pytest.approx([0.36, 0.72, 0.0])
    w = unmapped_warning(warnings)
    assert "mapped to growth[0] without these): ApplyToBasalECM(bool) = 1" in w
    assert any("morphofold's defaults used" in x and "bindCircumferenceXYToBasal absent" in x for x in warnings)
    s = scenario_from_dict(d, check_files=False)
    assert s.boundary.symmetry_y_fixed is False and s.mesh.symmetric_y is False


def test_pipette_fixed_basal_surface_and_noise(modelinputs):
    d, warnings = convert_modelinput(modelinputs / "pipette.modelinput")
    assert d["boundary"]["fixed_nodes"] == [{"region": "basal", "axes": ["x", "y", "z"]}]
    w = unmapped_warning(warnings)
    # the Young's modulus noise is mapped ([stiffness] noise_percent)
    assert d["stiffness"] == {"noise_percent": 20.0, "noise_seed": 0}
    assert "Noise(%-int) = 20 (line 30, after YoungsModulusApical, YoungsModulusBasal, YoungsModulusMid)" not in w
    assert "PipetteAspitarionActive(bool) = 1" in w and "Pressures(Pa) = 300 600" in w


# ---------------------------------------------------------------------------------------------
# Mesh path


def test_author_mesh_path_is_kept_with_a_warning(modelinputs):
    d, warnings = convert_modelinput(modelinputs / "morphogenesis_36h.modelinput")
    assert d["mesh"]["file"] == "../MeshFiles/WingAt48hr.mesh"
    assert any("MeshFile '../MeshFiles/WingAt48hr.mesh'" in w and "kept as is" in w for w in warnings)


def test_mesh_basename_found_in_the_data_dir(tmp_path, data_dir):
    f = tmp_path / "m.modelinput"
    f.write_text(
        "InputMeshParameters:\n  MeshInputMode(int-seeDocumentation): 4\n"
        "  MeshFile(full-path): /home/someone/TissueFolding/Exp48hr-noPeri_06.mesh\n  symmetricInY(bool): 1\n"
        "TimeParameters:\n  TimeStep(sec): 900\n  SimulationLength(sec): 1800\n"
    )
    d, warnings = convert_modelinput(f, data_dir=data_dir)
    assert d["mesh"]["file"] == "tissuefolding/meshes/Exp48hr-noPeri_06.mesh"
    assert not any("MeshFile" in w for w in warnings)
    s = scenario_from_dict(d, data_dir=data_dir)  # the file exists: a full load works
    assert s.data_path(s.mesh.file).name == "Exp48hr-noPeri_06.mesh"


def test_mesh_file_override_loads_fully(tmp_path, modelinputs, data_dir):
    d, warnings = convert_modelinput(
        modelinputs / "morphogenesis_36h.modelinput", mesh_file="tissuefolding/meshes/Exp48hr-noPeri_04.mesh"
    )
    assert d["mesh"]["file"] == "tissuefolding/meshes/Exp48hr-noPeri_04.mesh"
    assert not any("MeshFile" in w for w in warnings)
    out = tmp_path / "morphogenesis_36h.toml"
    write_scenario_toml(d, out, comment="\n".join(warnings))
    s = load_scenario(out, data_dir=data_dir)
    assert s.time.end_s == 36900.0 and s.drag.apical_pa_s_per_um == 16000.0
    text = out.read_text()
    assert text.startswith("# morphogenesis_36h.modelinput: not in the file, morphofold's defaults used")
    assert "\n# morphogenesis_36h.modelinput: not mapped" in text
    assert tomllib.loads(text)["mesh"] == {"file": "tissuefolding/meshes/Exp48hr-noPeri_04.mesh", "symmetric_y": True}


# ---------------------------------------------------------------------------------------------
# Writing


def test_write_is_atomic_and_validates(tmp_path, modelinputs):
    d, _ = convert_modelinput(modelinputs / "pipette.modelinput")
    out = tmp_path / "pipette.toml"
    out.write_text("old content\n")
    bad = {**d, "time": {"start_s": 0.0, "end_s": -1.0, "step_s": 10.0}}
    with pytest.raises(ScenarioError):
        write_scenario_toml(bad, out)
    assert out.read_text() == "old content\n"  # nothing written
    assert write_scenario_toml(d, out) == out
    assert tomllib.loads(out.read_text()) == d
    assert sorted(os.listdir(tmp_path)) == ["pipette.toml"]  # no temporary file left behind


@pytest.mark.data
def test_no_entry_silently_dropped_in_any_modelinput(tf_data):
    """Every entry of every shipped and reference modelinput (growth blocks included) is either
    consumed by a mapping or shown, with its value, in the one 'not mapped' warning."""
    from morphofold.io.tissuefolding.converter import _Converter

    files = sorted((tf_data / "modelinputs").glob("*.modelinput")) + sorted((tf_data / "reference").glob("*/modelinput"))
    assert len(files) == 8  # 3 shipped, reference cases A-D and F
    for path in files:
        converter = _Converter(parse_modelinput(path), mesh_file=None, data_dir=None)
        _, warnings = converter.run()
        unmapped = " ".join(w for w in warnings if "not mapped" in w)
        for section in converter.parsed.sections:
            for entry in section.all_entries():
                if entry.ident not in converter.consumed:
                    assert converter.show(entry) in unmapped, (path, entry.key)
