"""Growth functions (uniform, ring, grid map), clones, and the layers each one acts on."""

from __future__ import annotations

from typing import Any

from morphofold.io.tissuefolding.base import ConverterBase
from morphofold.io.tissuefolding.parser import (
    _GROWTH_TYPE_NAMES,
    UNIFORM_GROWTH_TYPE,
    ModelInputBlock,
    ModelInputEntry,
    ModelInputError,
)
from morphofold.io.tissuefolding.units import rates_per_h, seconds

__all__ = ["GrowthMapping"]


class GrowthMapping(ConverterBase):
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
            start_s, end_s = seconds(start), seconds(end)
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
                item["rates_per_h"] = rates_per_h(rates)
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
        item: dict[str, Any] = {"file": self.data_file_or_written(file_entry, "tissuefolding/growth_maps")}
        interp = self.take(section.get("GridGrowthsInterpolationType"))
        if interp is not None:
            if interp.int() not in (0, 1):
                raise interp.error(f"must be 0 (step) or 1 (linear), got {interp.int()}")
            # linear: TissueFolding's corner rules are [tissuefolding_compat] grid_corner_quarter_turns
            # and grid_isotropic_corners (case C reproduced, docs/verification.md)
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
