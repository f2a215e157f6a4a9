"""Mesh, time, materials, external drag, boundary fixes and output of a modelinput."""

from __future__ import annotations

import math
from typing import Any

from morphofold.io.tissuefolding.base import ConverterBase
from morphofold.io.tissuefolding.parser import ModelInputError
from morphofold.io.tissuefolding.units import seconds

__all__ = ["SetupMapping"]


class SetupMapping(ConverterBase):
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
            found = self.data_file(entry, "tissuefolding/meshes")
            if found is not None:
                mesh["file"] = found
            else:
                written = entry.string()
                mesh["file"] = written
                self.warnings.append(
                    f"{self.basename}:{entry.line}: MeshFile '{written}' is a path on the author's "
                    f"machine, neither beside the modelinput nor in tissuefolding/meshes/ of the data "
                    "directory: kept as is; pass mesh_file= (e.g. tissuefolding/meshes/Exp48hr-noPeri_04.mesh)"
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
        step_s, length_s = seconds(step), seconds(length)
        if step_s <= 0:
            raise step.error(f"must be > 0 (got {step_s:g} s)")
        # TissueFolding steps while t <= SimulationLength: floor(length / step) + 1 steps
        # (7200 s at 1800 s is 5 steps), so the scenario ends one step after the last multiple.
        steps = math.floor(length_s / step_s * (1.0 + 1e-12)) + 1
        end_s = steps * step_s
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
            if not images.bool():  # the image options only matter when images are saved
                self.take(s.get("ImageSaveInterval"))
                self.take(s.get("ImagesSaveDirectory"))
        data = s.get("SaveData")
        interval = s.get("DataSaveInterval")
        if data is not None and data.bool() and interval is not None:
            self.take(data)
            self.take(interval)
            output["interval_s"] = seconds(interval)
            image_interval = s.get("ImageSaveInterval")
            if images is not None and images.bool() and image_interval is not None:
                # morphofold renders pictures at each output: the same when the intervals agree.
                if seconds(image_interval) == output["interval_s"]:
                    self.take(image_interval)
        if output:
            self.scenario["output"] = output
