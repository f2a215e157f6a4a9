"""Explicit ECM and actin layers, and contact (adhesion, node collapse) of a modelinput."""

from __future__ import annotations

from typing import Any

from morphofold.io.tissuefolding.base import ConverterBase
from morphofold.io.tissuefolding.units import seconds

__all__ = ["LayersAndContactMapping"]


class LayersAndContactMapping(ConverterBase):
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
            ecm["poisson_ratio"] = self.scenario.get("materials", [{}])[0].get("poisson_ratio", 0.29)
            self.scenario["ecm"] = ecm
        elif on is not None:
            for e in s.entries:  # options of an ECM that is off
                self.take(e)
        a = self.section("ExplicitActinOptions")
        actin = self.take(a.get("ThereIsExplicitActin")) if a else None
        if actin is not None and actin.bool():
            self.scenario["actin"] = {}
            self.approximated.append(
                f"ThereIsExplicitActin = 1 (line {actin.line}): the actin row is the apical element row with "
                "the apical modulus and no z growth; TissueFolding's actin layer behaves otherwise in a way not "
                "yet found (case D: 46 % of the shape change after the first growth step)"
            )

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
