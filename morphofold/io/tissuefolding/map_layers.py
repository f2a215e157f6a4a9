"""Explicit ECM and actin layers, and contact (adhesion, node collapse) of a modelinput."""

from __future__ import annotations

from typing import Any

from morphofold.io.tissuefolding.base import ConverterBase
from morphofold.io.tissuefolding.units import seconds

__all__ = ["LayersAndContactMapping"]


class LayersAndContactMapping(ConverterBase):
    def map_ecm_and_actin(self) -> None:
        """ExplicitECMOptions -> [ecm], ExplicitActinOptions -> [actin] (layers by element
        placement, as ThereIsExplicitECM / ThereIsExplicitActin select them), with TissueFolding's
        materials of the two layers: the ECM's Poisson ratio 0, the actin's modulus
        YoungsModulusMid (:meth:`_actin_material`)."""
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
                ecm["remodelling_half_life_s"] = seconds(half_life)
            lateral = self.take(s.get("AddLateralECM"))
            # Absent (as in morphogenesis_36h): TissueFolding marks no element lateral ECM, so its
            # z-only growth of the lateral ECM acts on nothing (reference README); the same here.
            ecm["lateral"] = lateral.bool() if lateral is not None else False
            if lateral is None:
                self.defaults_used.append(
                    "AddLateralECM absent: ecm.lateral = false (TissueFolding marks no element lateral ECM)"
                )
            if self.section("PeripodialMembraneParameters") is None or not self._peripodial_on():
                self.take(s.get("ECMPeripodialYoungsModulus"))  # no peripodial membrane: no effect
            # TissueFolding's explicit ECM has Poisson ratio 0, whatever PoissonsRatio says: in case D
            # its ECM row keeps its thickness (mean change 0 to 1e-6 um while it is stretched in
            # plane), and nu = 0 with the actin rule below makes the first growth step exact
            # (docs/verification.md, rules table).
            ecm["poisson_ratio"] = 0.0
            self.scenario["ecm"] = ecm
        elif on is not None:
            for e in s.entries:  # options of an ECM that is off
                self.take(e)
        a = self.section("ExplicitActinOptions")
        actin = self.take(a.get("ThereIsExplicitActin")) if a else None
        if actin is not None and actin.bool():
            self.scenario["actin"] = self._actin_material(actin.line)

    def _actin_material(self, line: int) -> dict[str, Any]:
        """[actin]: TissueFolding's explicit actin row does not take YoungsModulusApical.

        In case D (apical 100, basal 25, mid 25 Pa) its actin row behaves as a 25 Pa layer with
        the tissue's PoissonsRatio: with the ECM's nu = 0 the first growth step then agrees to
        TissueFolding's float-rate floor, 2e-8 of the shape change (100 Pa: 63 %; 24 or 26 Pa:
        0.9 %; docs/verification.md). 25 Pa is YoungsModulusMid,
        YoungsModulusBasal and YoungsModulusApical / 4 alike there; the modulus is taken from
        YoungsModulusMid (the cell body's) and the import warns where the three differ.
        """
        by_placement = {tuple(m.get("placements", ())): m for m in self.scenario.get("materials", [])}
        mid = by_placement.get((), {"youngs_modulus_pa": 25.0, "poisson_ratio": 0.29})
        basal = by_placement.get(("basal",), mid)["youngs_modulus_pa"]
        apical = by_placement.get(("apical",), {"youngs_modulus_pa": 100.0})["youngs_modulus_pa"]
        e_mid = mid["youngs_modulus_pa"]
        if not (e_mid == basal == apical / 4.0):
            self.approximated.append(
                f"ThereIsExplicitActin = 1 (line {line}): the actin row's modulus is taken as YoungsModulusMid "
                f"({e_mid:g} Pa); TissueFolding's case D fixes it at 25 Pa, where YoungsModulusMid, -Basal and "
                f"-Apical/4 coincide; here they differ ({e_mid:g}, {basal:g}, {apical / 4.0:g} Pa), so which one "
                "TissueFolding uses is not known"
            )
        return {"youngs_modulus_pa": e_mid, "poisson_ratio": mid["poisson_ratio"]}

    def _peripodial_on(self) -> bool:
        p = self.section("PeripodialMembraneParameters")
        entry = p.get("AddPeripodialMembrane") if p else None
        return entry is not None and entry.bool()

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
        if merge is not None and (merge.bool() or not there_is_adhesion):
            self.take(merge)  # 1: what morphofold does; without adhesion the flag does nothing
        collapse = self.section("NodeCollapseOptions")
        on = self.take(collapse.get("ThereIsNodeCollapse")) if collapse else None
        there_is_collapse = on.bool() if on is not None else False
        if on is None:
            self.defaults_used.append("ThereIsNodeCollapse absent: no [contact.collapse]")
        self.scenario["contact"] = contact_effects(there_is_adhesion=there_is_adhesion,
                                                   there_is_node_collapse=there_is_collapse)
