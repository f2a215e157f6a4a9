"""Import TissueFolding ``.modelinput`` files as morphofold scenarios.

A ``.modelinput`` is a list of sections (an unindented ``Name:`` line) of indented
``Key(annotation): values`` entries. The annotation in parentheses says the type or unit
(``TimeStep(sec)``, ``MaxValue(fractionPerHour-DV,AP,AB)``). A line may hold several entries
(``YoungsModulusApical: 100.0  YoungsModulusBasal: 25.0 ...``), values may continue on the next
line (``cloneInformation(...):`` then the numbers), and some sections repeat a block of entries
(one block per growth function, started by ``GrowthFunctionType``).

:func:`parse_modelinput` gives the structure with line numbers; :func:`convert_modelinput` maps
what morphofold can express onto a scenario dict and returns, beside it, warnings. Every option it
cannot map goes, with its value and line, into ONE warning string; nothing is dropped silently.
Values that mean "off" in a way morphofold reproduces exactly (no noise, zero internal viscosity,
no fixed axis, zero peripodial/linker drag, ...) count as mapped.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from morphofold.config.loader import format_toml, scenario_from_dict
from morphofold.datadir import find_data_dir
from morphofold.io.atomic import atomic_write_text

__all__ = [
    "ModelInputError",
    "ModelInputEntry",
    "ModelInputBlock",
    "ModelInputSection",
    "ModelInput",
    "parse_modelinput",
    "convert_modelinput",
    "write_scenario_toml",
    "UNIFORM_GROWTH_TYPE",
]

#: TissueFolding's GrowthFunctionType code of uniform growth (MaxValue + Angle, no centre), as
#: in paperversion_full_options.modelinput; 2 is a ring (Centre, radii), 3 a grid growth map;
#: all three are mapped (morphofold.growth).
UNIFORM_GROWTH_TYPE = 1
_GROWTH_TYPE_NAMES = {1: "uniform", 2: "ring", 3: "grid map"}

#: Sections whose entries repeat as blocks, and the key that opens each block.
_BLOCK_STARTS = {
    "GrowthOptions": "GrowthFunctionType",
    "ShapeChangeOptions": "ShapeChangeFunctionType",
    "MyosinOptions": "InitialTime",
    "ECM_Perturbation": "ApplyToApicalECM",
    "Stiffness_Perturbation": "ApplyToApically",
    "ApicoBasalVolumeRedistributionOptions": "timeOfVolumeRedistribution",
}

_SECTION_LINE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*):\s*$")
_KEY_TOKEN = re.compile(r"^[A-Za-z_][^\s]*:$")


class ModelInputError(ValueError):
    """A ``.modelinput`` that cannot be read; the message is ``FILE:LINE: what``."""

    def __init__(self, path: str, line: int | None, message: str):
        self.path, self.line = path, line
        super().__init__(f"{path}:{line}: {message}" if line else f"{path}: {message}")


@dataclass(frozen=True, kw_only=True)
class ModelInputEntry:
    """One ``Key(annotation): values`` entry."""

    path: str
    line: int
    column: int  # position of the entry on its line (0 = first), to tell apart same-line keys
    key: str  # as written, without the colon: "TimeStep(sec)"
    name: str  # before the parenthesis: "TimeStep"
    annotation: str | None  # inside the parentheses: "sec"
    values: tuple[str, ...]

    @property
    def ident(self) -> tuple[int, int]:
        return (self.line, self.column)

    def text(self) -> str:
        """``Key = values`` as shown in warnings."""
        return f"{self.key} = {' '.join(self.values)}" if self.values else f"{self.key} = (no value)"

    def error(self, message: str) -> ModelInputError:
        return ModelInputError(self.path, self.line, f"{self.key}: {message}")

    def _need(self, count: int) -> None:
        if len(self.values) < count:
            raise self.error(f"expected {count} value(s), got {len(self.values)}")

    def float(self, index: int = 0) -> float:
        self._need(index + 1)
        try:
            return float(self.values[index])
        except ValueError:
            raise self.error(f"not a number: {self.values[index]!r}") from None

    def floats(self, count: int) -> tuple[float, ...]:
        return tuple(self.float(i) for i in range(count))

    def int(self, index: int = 0) -> int:
        self._need(index + 1)
        try:
            return int(self.values[index])
        except ValueError:
            raise self.error(f"not an integer: {self.values[index]!r}") from None

    def bool(self, index: int = 0) -> bool:
        value = self.int(index)
        if value not in (0, 1):
            raise self.error(f"expected 0 or 1, got {self.values[index]!r}")
        return bool(value)

    def string(self) -> str:
        self._need(1)
        return " ".join(self.values)


@dataclass(frozen=True, kw_only=True)
class ModelInputBlock:
    """A repeated block of a section (one growth function, one myosin function, ...)."""

    index: int  # 1-based, as the blocks are counted in messages
    line: int
    entries: tuple[ModelInputEntry, ...]

    def get(self, name: str) -> ModelInputEntry | None:
        return next((e for e in self.entries if e.name == name), None)


@dataclass(frozen=True, kw_only=True)
class ModelInputSection:
    """A section: entries before the first block, then the blocks."""

    name: str
    line: int
    entries: tuple[ModelInputEntry, ...]
    blocks: tuple[ModelInputBlock, ...] = ()

    def get(self, name: str) -> ModelInputEntry | None:
        """The first section-level entry called ``name`` (key before the parenthesis)."""
        return next((e for e in self.entries if e.name == name), None)

    def all_entries(self) -> tuple[ModelInputEntry, ...]:
        return self.entries + tuple(e for b in self.blocks for e in b.entries)


@dataclass(frozen=True, kw_only=True)
class ModelInput:
    """A parsed ``.modelinput`` file."""

    path: str
    sections: tuple[ModelInputSection, ...] = field(default=())

    def section(self, name: str) -> ModelInputSection | None:
        return next((s for s in self.sections if s.name == name), None)


# ---------------------------------------------------------------------------------------------
# Parsing


def _split_key(token: str) -> tuple[str, str | None]:
    key = token[:-1]
    i = key.find("(")
    if i < 0:
        return key, None
    j = key.rfind(")")
    return key[:i], key[i + 1 : j if j > i else len(key)]


def parse_modelinput(path: str | os.PathLike[str]) -> ModelInput:
    """Parse a TissueFolding ``.modelinput`` into sections, entries and blocks.

    Raises
    ------
    ModelInputError
        ``FILE:LINE: ...`` for text outside a section, values without a key, a repeated
        section, or a block count that disagrees with its ``Number...`` entry.
    """
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ModelInputError(name, None, f"cannot read ({exc.strerror or exc})") from None

    sections: list[tuple[str, int]] = []
    # Entries as dicts while parsing: values may continue on the next line.
    pending: dict[str, Any] | None = None  # the last entry, still open for continuation values
    raw_entries: list[dict[str, Any]] = []
    section_of: list[int] = []

    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip()
        if not line.strip():
            continue
        if not line[0].isspace():
            m = _SECTION_LINE.match(line)
            if not m:
                raise ModelInputError(name, number, f"expected a section header 'Name:', got {line.strip()!r}")
            if any(s[0] == m.group(1) for s in sections):
                first = next(s[1] for s in sections if s[0] == m.group(1))
                raise ModelInputError(name, number, f"section {m.group(1)} repeated (first at line {first})")
            sections.append((m.group(1), number))
            pending = None
            continue
        if not sections:
            raise ModelInputError(name, number, "entry before the first section header")
        tokens = line.split()
        column = 0
        for token in tokens:
            if _KEY_TOKEN.match(token):
                key_name, annotation = _split_key(token)
                pending = {
                    "line": number,
                    "column": column,
                    "key": token[:-1],
                    "name": key_name,
                    "annotation": annotation,
                    "values": [],
                }
                raw_entries.append(pending)
                section_of.append(len(sections) - 1)
                column += 1
            else:
                if pending is None:
                    raise ModelInputError(name, number, f"value {token!r} without a key")
                pending["values"].append(token)

    per_section: list[list[ModelInputEntry]] = [[] for _ in sections]
    for raw_entry, s_index in zip(raw_entries, section_of):
        per_section[s_index].append(
            ModelInputEntry(
                path=name,
                line=raw_entry["line"],
                column=raw_entry["column"],
                key=raw_entry["key"],
                name=raw_entry["name"],
                annotation=raw_entry["annotation"],
                values=tuple(raw_entry["values"]),
            )
        )

    out: list[ModelInputSection] = []
    for (s_name, s_line), entries in zip(sections, per_section):
        start = _BLOCK_STARTS.get(s_name)
        head: list[ModelInputEntry] = []
        blocks: list[list[ModelInputEntry]] = []
        for e in entries:
            if start is not None and e.name == start:
                blocks.append([e])
            elif blocks:
                blocks[-1].append(e)
            else:
                head.append(e)
        section = ModelInputSection(
            name=s_name,
            line=s_line,
            entries=tuple(head),
            blocks=tuple(
                ModelInputBlock(index=i + 1, line=b[0].line, entries=tuple(b)) for i, b in enumerate(blocks)
            ),
        )
        if s_name == "GrowthOptions":
            count = section.get("NumberofGrowthFunctions")
            if count is not None and count.int() != len(section.blocks):
                raise count.error(
                    f"says {count.int()} growth functions but {len(section.blocks)} "
                    "GrowthFunctionType blocks follow"
                )
        out.append(section)
    return ModelInput(path=name, sections=tuple(out))


# ---------------------------------------------------------------------------------------------
# Conversion


def _seconds(entry: ModelInputEntry) -> float:
    unit = (entry.annotation or "").lower()
    if unit.startswith("sec") or unit in ("s", "number-times(sec)"):
        return entry.float()
    if unit.startswith("hour") or unit.startswith("hr"):
        return entry.float() * 3600.0
    raise entry.error(f"unknown time unit {entry.annotation!r} (expected sec or hour)")


def _rates_per_h(entry: ModelInputEntry) -> list[float]:
    unit = (entry.annotation or "").lower()
    values = list(entry.floats(3))
    if "perhour" in unit or "per_hour" in unit or "perhr" in unit:
        return values
    if "persec" in unit or "per_sec" in unit:
        return [v * 3600.0 for v in values]
    raise entry.error(f"unknown rate unit {entry.annotation!r} (expected fractionPerHour)")


class _Converter:
    def __init__(self, parsed: ModelInput, *, mesh_file: str | None, data_dir: str | os.PathLike[str] | None):
        self.parsed = parsed
        self.mesh_file = mesh_file
        self.data_dir = data_dir
        self.consumed: set[tuple[int, int]] = set()
        # Unmapped things: (group title, entries, reason) in file order.
        self.unmapped: list[tuple[str, list[ModelInputEntry]]] = []
        self.warnings: list[str] = []
        self.defaults_used: list[str] = []
        self.scenario: dict[str, Any] = {}
        self.basename = Path(parsed.path).name

    # -- helpers ------------------------------------------------------------------------------

    def show(self, entry: ModelInputEntry) -> str:
        """``Key = values``, with its line when the key alone does not identify it (a key that
        repeats in its section, or one sharing a line, like the Noise after each modulus)."""
        groups = [g for s in self.parsed.sections for g in (s.entries, *(b.entries for b in s.blocks))]
        group = next(g for g in groups if any(e.ident == entry.ident for e in g))
        same_name = sum(1 for e in group if e.name == entry.name)
        before = [e.name for e in group if e.line == entry.line and e.column < entry.column]
        if before:
            return f"{entry.text()} (line {entry.line}, after {', '.join(before)})"
        if same_name > 1:
            return f"{entry.text()} (line {entry.line})"
        return entry.text()

    def take(self, entry: ModelInputEntry | None) -> ModelInputEntry | None:
        if entry is not None:
            self.consumed.add(entry.ident)
        return entry

    def take_if(self, entry: ModelInputEntry | None, neutral: Iterable[float]) -> None:
        """Consume an entry whose every value is neutral (morphofold does exactly that)."""
        if entry is None:
            return
        try:
            values = [float(v) for v in entry.values]
        except ValueError:
            return
        if values and all(v in tuple(neutral) for v in values):
            self.take(entry)

    def section(self, name: str) -> Any:
        return self.parsed.section(name)

    # -- mapping ------------------------------------------------------------------------------

    def run(self) -> tuple[dict[str, Any], list[str]]:
        stem = Path(self.parsed.path).stem
        self.scenario["scenario"] = {
            "name": stem,
            "description": f"Imported from the TissueFolding input {self.basename}.",
        }
        self.map_mesh()
        self.map_time()
        self.map_materials()
        self.map_ecm_and_actin()
        self.map_drag()
        self.map_growth()
        self.map_clones()
        self.map_boundary()
        self.map_contact()
        self.map_output()
        self.finish_growth()
        self.collect_unmapped()
        warnings = list(self.warnings)
        if self.defaults_used:
            warnings.append(
                f"{self.basename}: not in the file, morphofold's defaults used: " + "; ".join(self.defaults_used)
            )
        if self.unmapped:
            groups = [f"{title}: " + ", ".join(self.show(e) for e in entries) for title, entries in self.unmapped]
            warnings.append(
                f"{self.basename}: not mapped (morphofold has no equivalent yet), left out of the "
                "scenario: " + "; ".join(groups)
            )
        return self.scenario, warnings

    def map_mesh(self) -> None:
        s = self.section("InputMeshParameters")
        mesh: dict[str, Any] = {}
        mode = self.take(s.get("MeshInputMode")) if s else None
        if mode is not None and mode.int() != 4 and self.mesh_file is None:
            raise mode.error(
                f"MeshInputMode {mode.int()} is not supported (only 4, a .mesh file): pass mesh_file="
            )
        if mode is not None and mode.int() != 4:
            self.consumed.discard(mode.ident)  # listed as unmapped: the override replaces it
        entry = s.get("MeshFile") if s else None
        if self.mesh_file is not None:
            mesh["file"] = str(self.mesh_file)
            self.take(entry)
        elif entry is not None:
            self.take(entry)
            written = entry.string()
            base = Path(written.replace("\\", "/")).name
            candidate = f"tissuefolding/meshes/{base}"
            root = find_data_dir(self.data_dir)
            if root is not None and (root / candidate).is_file():
                mesh["file"] = candidate
            else:
                mesh["file"] = written
                self.warnings.append(
                    f"{self.basename}:{entry.line}: MeshFile '{written}' is a path on the author's "
                    f"machine and {candidate} is not in the data directory: kept as is; pass "
                    "mesh_file= (e.g. tissuefolding/meshes/Exp48hr-noPeri_04.mesh)"
                )
        else:
            raise ModelInputError(self.parsed.path, None, "no InputMeshParameters MeshFile and no mesh_file given")
        sym_y = self.take(s.get("symmetricInY")) if s else None
        mesh["symmetric_y"] = sym_y.bool() if sym_y is not None else False
        if sym_y is None:
            self.defaults_used.append("symmetricInY absent: taken as 0 (whole tissue)")
        if s:
            self.take_if(s.get("symmetricInX"), (0.0,))
        self.scenario["mesh"] = mesh
        self.scenario["boundary"] = {"symmetry_y_fixed": mesh["symmetric_y"]}

    def map_time(self) -> None:
        s = self.section("TimeParameters")
        step = self.take(s.get("TimeStep")) if s else None
        length = self.take(s.get("SimulationLength")) if s else None
        if step is None or length is None:
            raise ModelInputError(self.parsed.path, s.line if s else None, "TimeParameters needs TimeStep and SimulationLength")
        step_s, length_s = _seconds(step), _seconds(length)
        if step_s <= 0:
            raise step.error(f"must be > 0 (got {step_s:g} s)")
        end_s = length_s
        if length_s < step_s:
            # TissueFolding steps while t < length: a length below one step runs at most one.
            end_s = step_s
            self.warnings.append(
                f"{self.basename}:{length.line}: SimulationLength {length_s:g} s is shorter than one "
                f"time step; the scenario needs end > start: end_s set to one step ({step_s:g} s)"
            )
        self.scenario["time"] = {"start_s": 0.0, "end_s": end_s, "step_s": step_s}

    def map_materials(self) -> None:
        s = self.section("PysicalProperties")
        if s is None:
            self.defaults_used.append("PysicalProperties absent: default materials")
            return
        e_apical = self.take(s.get("YoungsModulusApical"))
        e_basal = self.take(s.get("YoungsModulusBasal"))
        e_mid = self.take(s.get("YoungsModulusMid"))
        nu = self.take(s.get("PoissonsRatio"))
        if not (e_apical and e_basal and e_mid and nu):
            raise ModelInputError(
                self.parsed.path, s.line, "PysicalProperties needs YoungsModulusApical, -Basal, -Mid and PoissonsRatio"
            )
        poisson = nu.float()
        self.scenario["materials"] = [
            {"youngs_modulus_pa": e_mid.float(), "poisson_ratio": poisson},
            {"placements": ["basal"], "youngs_modulus_pa": e_basal.float(), "poisson_ratio": poisson},
            {"placements": ["apical"], "youngs_modulus_pa": e_apical.float(), "poisson_ratio": poisson},
        ]
        for e in s.entries:
            if e.name == "Noise" and e.line == e_mid.line and e.float() > 0:
                # Young's modulus noise (% of the value): morphofold's [stiffness] noise, uniform ±%.
                self.take(e)
                self.scenario["stiffness"] = {"noise_percent": e.float(), "noise_seed": 0}
                self.defaults_used.append("Young's modulus Noise: morphofold's noise_seed 0 (uniform ± %)")
            # No noise and no internal viscosity is what morphofold does.
            elif e.name == "Noise" or e.name in ("ApicalViscosity", "BasalViscosity", "MidLineViscosity"):
                self.take_if(e, (0.0,))

    def map_ecm_and_actin(self) -> None:
        """ExplicitECMOptions -> [ecm], ExplicitActinOptions -> [actin] (layers by element
        placement, as ThereIsExplicitECM / ThereIsExplicitActin select them)."""
        s = self.section("ExplicitECMOptions")
        on = self.take(s.get("ThereIsExplicitECM")) if s else None
        if on is not None and on.bool():
            ecm: dict[str, Any] = {}
            modulus = self.take(s.get("ECMColumnarYoungsModulus"))
            if modulus is not None:
                ecm["youngs_modulus_pa"] = modulus.float()
            else:
                self.defaults_used.append("ECMColumnarYoungsModulus absent: ecm.youngs_modulus_pa 1600 Pa")
            half_life = self.take(s.get("ECMRemodellingHalfLife"))
            if half_life is not None and half_life.float() > 0:
                ecm["remodelling_half_life_s"] = _seconds(half_life)
            lateral = self.take(s.get("AddLateralECM"))
            # Absent (as in morphogenesis_36h, whose lateral ECM grows in z): a lateral ECM.
            ecm["lateral"] = lateral.bool() if lateral is not None else True
            if self.section("PeripodialMembraneParameters") is None or not self._peripodial_on():
                self.take(s.get("ECMPeripodialYoungsModulus"))  # no peripodial membrane: no effect
            ecm["poisson_ratio"] = self.scenario.get("materials", [{}])[0].get("poisson_ratio", 0.29)
            self.scenario["ecm"] = ecm
        elif on is not None:
            for e in s.entries:  # options of an ECM that is off
                self.take(e)
        a = self.section("ExplicitActinOptions")
        actin = self.take(a.get("ThereIsExplicitActin")) if a else None
        if actin is not None and actin.bool():
            self.scenario["actin"] = {}

    def _peripodial_on(self) -> bool:
        p = self.section("PeripodialMembraneParameters")
        entry = p.get("AddPeripodialMembrane") if p else None
        return entry is not None and entry.bool()

    def map_drag(self) -> None:
        s = self.section("ExternalViscositySetup")
        if s is None:
            self.defaults_used.append("ExternalViscositySetup absent: default drag")
            return
        drag: dict[str, Any] = {}
        apical = self.take(s.get("DiscProperApicalExternalViscosity"))
        basal = self.take(s.get("DiscProperBasalExternalViscosity"))
        if apical is not None:
            drag["apical_pa_s_per_um"] = apical.float()
        if basal is not None:
            drag["basal_pa_s_per_um"] = basal.float()
        self.take_if(s.get("ExtendToWholeTissue"), (0.0,))
        for e in s.entries:
            if e.name.startswith(("PeripodialMembrane", "LinkerZone")):
                self.take_if(e, (0.0,))  # no peripodial membrane or linker zone in morphofold
        self.scenario["drag"] = drag

    def map_growth(self) -> None:
        s = self.section("GrowthOptions")
        if s is None:
            return
        self.take(s.get("NumberofGrowthFunctions"))
        growth: list[dict[str, Any]] = []
        self.growth_blocks: list[tuple[str, ModelInputBlock, dict[str, Any]]] = []
        has_grid = False
        for block in s.blocks:
            kind_entry = block.get("GrowthFunctionType")
            kind = kind_entry.int() if kind_entry is not None else -1
            label = _GROWTH_TYPE_NAMES.get(kind, "unknown type")
            title = f"GrowthOptions growth function {block.index} (line {block.line}, type {kind} {label}"
            if kind == 3:
                has_grid = True
            if kind not in (UNIFORM_GROWTH_TYPE, 2, 3):
                self.unmapped.append((title + ")", list(block.entries)))
                continue
            start = block.get("InitialTime")
            end = block.get("FinalTime")
            if start is None or end is None:
                raise kind_entry.error(f"{label} growth needs InitialTime and FinalTime")
            start_s, end_s = _seconds(start), _seconds(end)
            if end_s <= start_s:
                self.unmapped.append((title + ", FinalTime not after InitialTime: never active)", list(block.entries)))
                continue
            targets = self.growth_targets(block)
            if not targets:
                self.unmapped.append((title + ", ApplyTo* all 0: applies to no tissue)", list(block.entries)))
                continue
            item: dict[str, Any] = {"type": {1: "uniform", 2: "ring", 3: "grid"}[kind]}
            if kind == 3:
                item.update(self.grid_growth_item(block, kind_entry, s))
            else:
                rates = block.get("MaxValue")
                if rates is None:
                    raise kind_entry.error(f"{label} growth needs MaxValue")
                angle = block.get("Angle")
                if kind == 2:
                    item.update(self.ring_growth_item(block, kind_entry))
                item["rates_per_h"] = _rates_per_h(rates)
                item["angle_deg"] = angle.float() if angle is not None else 0.0
                self.take(rates)
                self.take(angle)
            item.update({"start_s": start_s, "end_s": end_s, "layers": targets})
            for e in (kind_entry, start, end):
                self.take(e)
            growth.append(item)
            self.growth_blocks.append((title, block, item))
        if not has_grid:
            # Grid-map options only matter with grid growth functions.
            for key in ("GridGrowthsPinnedOnInitialMesh", "PinningUpdateTimes", "GridGrowthsInterpolationType"):
                self.take(s.get(key))
        if growth:
            self.scenario["growth"] = growth

    #: TissueFolding ApplyTo* flags and the layer names (contract between branches) they select.
    _GROWTH_TARGETS = {
        "ApplyToColumnarLayer": "columnar",
        "ApplyToBasalECM": "basal_ecm",
        "ApplyToLateralECM": "lateral_ecm",
        "ApplyToPeripodialMembrane": None,  # morphofold has no peripodial membrane
    }

    def growth_targets(self, block: ModelInputBlock) -> list[str]:
        """Layer names the block's set ApplyTo* flags select (flags at 0 consumed; peripodial left)."""
        layers = []
        for e in block.entries:
            if e.name in self._GROWTH_TARGETS:
                if not e.bool():
                    self.take(e)
                elif self._GROWTH_TARGETS[e.name] is not None:
                    layers.append(self._GROWTH_TARGETS[e.name])
        return layers

    def ring_growth_item(self, block: ModelInputBlock, kind_entry: ModelInputEntry) -> dict[str, Any]:
        centre, inner, outer = block.get("Centre"), block.get("InnerRadius"), block.get("OuterRadius")
        if centre is None or inner is None or outer is None:
            raise kind_entry.error("ring growth needs Centre, InnerRadius and OuterRadius")
        for e in (centre, inner, outer):
            self.take(e)
        return {"centre_um": list(centre.floats(2)), "inner_radius_um": inner.float(), "outer_radius_um": outer.float()}

    def grid_growth_item(self, block: ModelInputBlock, kind_entry: ModelInputEntry, section) -> dict[str, Any]:
        file_entry = block.get("Filename")
        if file_entry is None:
            raise kind_entry.error("grid growth needs Filename")
        self.take(file_entry)
        item: dict[str, Any] = {"file": self.data_file(file_entry, "tissuefolding/growth_maps")}
        interp = self.take(section.get("GridGrowthsInterpolationType"))
        if interp is not None:
            if interp.int() not in (0, 1):
                raise interp.error(f"must be 0 (step) or 1 (linear), got {interp.int()}")
            item["interpolation"] = "linear" if interp.int() == 1 else "step"
        pinned = self.take(section.get("GridGrowthsPinnedOnInitialMesh"))
        if pinned is not None and pinned.bool():
            item["positions"] = "pinned"
            times = self.take(section.get("PinningUpdateTimes"))
            if times is not None:
                count = times.int(0)
                values = times.floats(count + 1)[1:]
                unit = (times.annotation or "").lower()
                scale = 3600.0 if "hour" in unit or "(hr" in unit else 1.0
                item["pin_times_s"] = [v * scale for v in values]
        elif pinned is not None:
            self.take(section.get("PinningUpdateTimes"))  # only used when pinned
        z = block.get("zRange")
        if z is not None:
            z0, z1 = z.floats(2)
            self.take(z)
            if not (z0 <= 0.0 and z1 >= 1.0):
                item["z_range"] = [z0, z1]
        return item

    def data_file(self, entry: ModelInputEntry, folder: str) -> str:
        """``folder/<basename>`` when the data directory has it, else the path as written (warned)."""
        written = entry.string()
        base = Path(written.replace("\\", "/")).name
        candidate = f"{folder}/{base}"
        root = find_data_dir(self.data_dir)
        if root is not None and (root / candidate).is_file():
            return candidate
        self.warnings.append(
            f"{self.basename}:{entry.line}: {entry.name} '{written}' is a path on the author's machine "
            f"and {candidate} is not in the data directory: kept as is"
        )
        return written

    def map_clones(self) -> None:
        s = self.section("MutationOptions")
        if s is None:
            return
        count = s.get("numberOfClones")
        info = s.get("cloneInformation")
        n = count.int() if count is not None else 0
        if n == 0:
            self.take(count)
            self.take(info)
            return
        if info is None:
            raise count.error(f"{n} clone(s) but no cloneInformation")
        values = info.floats(5 * n)
        clones = []
        for k in range(n):
            rel_x, rel_y, radius, absolute, value = values[5 * k : 5 * k + 5]
            if absolute != 0.0 or not (0.0 <= rel_x <= 1.0 and 0.0 <= rel_y <= 1.0) or radius <= 0.0:
                return  # absolute clone rates or a centre outside the tissue: listed as unmapped
            clones.append({"type": "clone", "centre_rel": [rel_x, rel_y], "radius_um": radius, "multiplier": value})
        self.take(count)
        self.take(info)
        self.scenario.setdefault("growth", []).extend(clones)

    def finish_growth(self) -> None:
        """Drop growth targets (layers) the scenario's mesh lacks, listing their flags as unmapped."""
        if not getattr(self, "growth_blocks", None):
            return
        from pydantic import TypeAdapter

        from morphofold.config.schema import FILE_MESH_LAYER, MeshSpec

        try:
            known = set(TypeAdapter(MeshSpec).validate_python(self.scenario["mesh"]).layer_names)
        except Exception:  # an invalid mesh section is reported by the scenario validation
            known = {FILE_MESH_LAYER}
        # The explicit ECM / actin layers exist once map_ecm_and_actin has mapped them.
        ecm, actin = self.scenario.get("ecm"), self.scenario.get("actin")
        if ecm is not None and ecm.get("enabled", True):
            known.add("basal_ecm")
            if ecm.get("lateral", True):
                known.add("lateral_ecm")
        has_actin = actin is not None and actin.get("enabled", True)
        if has_actin:
            known.add("apical_actin")
        flag_of = {v: k for k, v in self._GROWTH_TARGETS.items() if v is not None}
        flag_of["apical_actin"] = "ApplyToColumnarLayer"
        kept = []
        for title, block, item in self.growth_blocks:
            if has_actin and "columnar" in item["layers"]:
                # TissueFolding's actin row is the apical row of the columnar layer with its own
                # stiffness: growth of the columnar layer grows it too.
                item["layers"] = [*item["layers"], "apical_actin"]
            missing = [layer for layer in item["layers"] if layer not in known]
            item["layers"] = [layer for layer in item["layers"] if layer in known]
            for layer in item["layers"]:
                self.take(block.get(flag_of[layer]))
            if not item["layers"]:
                self.unmapped.append((title + f", its layers ({', '.join(missing)}) are not in this mesh)", list(block.entries)))
                for e in block.entries:
                    self.consumed.discard(e.ident)
                continue
            kept.append(item)
            leftover = [e for e in block.entries if e.ident not in self.consumed]
            if leftover:
                index = len(kept) - 1
                self.unmapped.append((title + f", mapped to growth[{index}] without these)", leftover))
        clones = [g for g in self.scenario.get("growth", []) if g["type"] == "clone"]
        if kept or clones:
            self.scenario["growth"] = kept + clones
        else:
            self.scenario.pop("growth", None)

    def take_if_range(self, entry: ModelInputEntry) -> None:
        # zRange 0 1 covers the whole thickness, which is what a morphofold growth source does.
        try:
            low, high = entry.floats(2)
        except ModelInputError:
            return
        if low <= 0.0 and high >= 1.0:
            self.take(entry)

    def map_contact(self) -> None:
        """AdhesionOptions / NodeCollapseOptions -> [contact] (spec section 2.6), through
        ``morphofold.io.tissuefolding_effects.contact_effects``: packing (always on in
        TissueFolding), adhesion and collapse only when switched on. Absent sections: off."""
        from morphofold.io.tissuefolding_effects import contact_effects

        adhesion = self.section("AdhesionOptions")
        on = self.take(adhesion.get("ThereIsAdhesion")) if adhesion else None
        there_is_adhesion = on.bool() if on is not None else False
        if on is None:
            self.defaults_used.append("ThereIsAdhesion absent: no [contact.adhesion]")
        merge = adhesion.get("CollapseNodesOnAdhesion") if adhesion else None
        # morphofold's adhesion always moves both nodes to the mid-point and merges their DOFs
        # (spec 2.6.2), i.e. CollapseNodesOnAdhesion = 1; 0 has no equivalent and stays listed.
        if merge is not None and merge.bool():
            self.take(merge)
        collapse = self.section("NodeCollapseOptions")
        on = self.take(collapse.get("ThereIsNodeCollapse")) if collapse else None
        there_is_collapse = on.bool() if on is not None else False
        if on is None:
            self.defaults_used.append("ThereIsNodeCollapse absent: no [contact.collapse]")
        self.scenario["contact"] = contact_effects(there_is_adhesion=there_is_adhesion,
                                                   there_is_node_collapse=there_is_collapse)

    def map_boundary(self) -> None:
        boundary = self.scenario["boundary"]
        s = self.section("NodeBindingOptions")
        bind = self.take(s.get("bindCircumferenceXYToBasal")) if s else None
        if bind is not None:
            boundary["circumference_no_bending"] = bind.bool()
        else:
            boundary["circumference_no_bending"] = False
            self.defaults_used.append(
                "bindCircumferenceXYToBasal absent: circumference_no_bending = false (not bound)"
            )
        fix = self.section("NodeFixingOptions")
        if fix is None:
            return
        regions = {
            "ApicSurfaceFix": ("apical", "FixApicalExtVisc"),
            "BasalSurfaceFix": ("basal", "FixBasalExtVisc"),
            "CircumferenceFix": ("circumference", "FixCircWithExtVisc"),
            "ApicCircumFix": ("apical_circumference", "FixApicCircWithExtVisc"),
            "BasalCircumFix": ("basal_circumference", "FixBasalCircWithExtVisc"),
            "LinkerApicCircumFix": (None, "FixLinkerApicCircWithExtVisc"),
            "LinkerBasalCircumFix": (None, "FixLinkerBasalCircWithExtVisc"),
            "NotumFix": (None, "FixNotumExtVisc"),
        }
        fixed: list[dict[str, Any]] = []
        viscous_fix_used = False
        for key, (region, visc_key) in regions.items():
            entry = fix.get(key)
            if entry is None:
                continue
            flags = [entry.bool(i) for i in range(3)]
            visc = fix.get(visc_key)
            if not any(flags):
                self.take(entry)  # nothing fixed: the viscous-fix flag does nothing either
                self.take(visc)
                continue
            uses_visc = visc is not None and visc.bool()
            if region is None or uses_visc:
                viscous_fix_used = viscous_fix_used or uses_visc
                continue  # listed as unmapped
            fixed.append({"region": region, "axes": [a for a, f in zip("xyz", flags) if f]})
            self.take(entry)
            self.take(visc)
        if not viscous_fix_used:
            self.take(fix.get("FixingViscosity"))  # only used by fixes "with external viscosity"
        if fixed:
            boundary["fixed_nodes"] = fixed

    def map_output(self) -> None:
        s = self.section("SaveOptions")
        if s is None:
            return
        output: dict[str, Any] = {}
        images = self.take(s.get("SaveImages"))
        if images is not None:
            output["pictures"] = images.bool()
        data = s.get("SaveData")
        interval = s.get("DataSaveInterval")
        if data is not None and data.bool() and interval is not None:
            self.take(data)
            self.take(interval)
            output["interval_s"] = _seconds(interval)
            image_interval = s.get("ImageSaveInterval")
            if images is not None and images.bool() and image_interval is not None:
                # morphofold renders pictures at each output: the same when the intervals agree.
                if _seconds(image_interval) == output["interval_s"]:
                    self.take(image_interval)
        if output:
            self.scenario["output"] = output

    def collect_unmapped(self) -> None:
        listed = {e.ident for _, entries in self.unmapped for e in entries}
        groups: list[tuple[int, str, list[ModelInputEntry]]] = [
            (entries[0].line if entries else 0, title, entries) for title, entries in self.unmapped
        ]
        for section in self.parsed.sections:
            head = [e for e in section.entries if e.ident not in self.consumed and e.ident not in listed]
            if head:
                groups.append((head[0].line, f"{section.name} (line {section.line})", head))
            for block in section.blocks:
                rest = [e for e in block.entries if e.ident not in self.consumed and e.ident not in listed]
                if rest:
                    groups.append((block.line, f"{section.name} block {block.index} (line {block.line})", rest))
        groups.sort(key=lambda g: g[0])
        self.unmapped = [(title, entries) for _, title, entries in groups]


def convert_modelinput(
    path: str | os.PathLike[str],
    *,
    mesh_file: str | os.PathLike[str] | None = None,
    data_dir: str | os.PathLike[str] | None = None,
) -> tuple[dict[str, Any], list[str]]:
    """Map a TissueFolding ``.modelinput`` onto a morphofold scenario dict.

    Parameters
    ----------
    path
        The ``.modelinput`` file.
    mesh_file
        Mesh to use instead of the file's ``MeshFile`` (data-relative or absolute), which names
        a path on the author's machine.
    data_dir
        Data directory in which ``tissuefolding/meshes/<MeshFile's name>`` is looked up.

    Returns
    -------
    (dict, list of str)
        The scenario as nested dicts (validate with ``morphofold.config.scenario_from_dict``; write
        with :func:`write_scenario_toml`), and warnings: the mesh path kept as written, values
        changed to fit the schema, defaults used for absent options, and ONE string listing
        every option not mapped, with its value and line.

    Maps: MeshFile, symmetricInY (mesh and symmetry-line fixing), TimeStep and SimulationLength,
    YoungsModulusApical/Basal/Mid (material rules by placement) and PoissonsRatio, their Noise
    ([stiffness] noise_percent), ExplicitECMOptions ([ecm]: ECMColumnarYoungsModulus,
    ECMRemodellingHalfLife, AddLateralECM), ThereIsExplicitActin ([actin]), the disc
    proper apical/basal external viscosities, bindCircumferenceXYToBasal, NodeFixingOptions
    surface and circumference fixes without external viscosity, growth functions of type 1
    (uniform), 2 (ring: Centre, InnerRadius, OuterRadius) and 3 (grid map: Filename found as
    tissuefolding/growth_maps/<name> in the data directory, zRange) with their windows and
    ApplyTo* flags as layers (columnar, basal_ecm, lateral_ecm, where the mesh has them),
    GridGrowthsPinnedOnInitialMesh / PinningUpdateTimes / GridGrowthsInterpolationType, clones
    of MutationOptions with a relative centre in the tissue and a fold increase, SaveImages and
    DataSaveInterval.
    """
    parsed = parse_modelinput(path)
    return _Converter(parsed, mesh_file=None if mesh_file is None else str(mesh_file), data_dir=data_dir).run()


def write_scenario_toml(
    scenario_dict: dict[str, Any],
    path: str | os.PathLike[str],
    *,
    comment: str | None = None,
) -> Path:
    """Validate a scenario dict and write it as TOML, atomically (temporary file + os.replace).

    Data files are not checked (an imported scenario may name a mesh on another machine).
    ``comment`` (e.g. the import warnings) goes at the top, each line prefixed with ``# ``.

    Raises
    ------
    morphofold.config.ScenarioError
        The dict does not validate; nothing is written.
    """
    scenario_from_dict(scenario_dict, str(path), check_files=False)
    return atomic_write_text(path, format_toml(scenario_dict, comment=comment))
