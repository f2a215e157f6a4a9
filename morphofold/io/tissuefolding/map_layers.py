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
        materials of the two layers: the ECM's Poisson ratio 0, the actin's modulus by its
        placement in the cell layer (:meth:`_warn_cell_layer_placement`)."""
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
            # plane), and nu = 0 with the cell-layer placement rule makes the first growth step
            # exact in cases D and F (docs/verification.md, rules table).
            ecm["poisson_ratio"] = 0.0
            self.scenario["ecm"] = ecm
        elif on is not None:
            for e in s.entries:  # options of an ECM that is off
                self.take(e)
        a = self.section("ExplicitActinOptions")
        actin = self.take(a.get("ThereIsExplicitActin")) if a else None
        actin_on = actin is not None and actin.bool()
        if actin_on:
            # no modulus of its own: the placement rules give it (_warn_cell_layer_placement)
            self.scenario["actin"] = {"enabled": True}
        if "ecm" in self.scenario:
            self._warn_cell_layer_placement(on.line, actin_on)

    def _warn_cell_layer_placement(self, ecm_line: int, actin_on: bool) -> None:
        """Where the data do not fix TissueFolding's moduli of the cell rows on its explicit ECM.

        With the ECM its rows take YoungsModulusApical / -Mid / -Basal by their placement within
        the cell layer on the ECM (``[tissuefolding_compat] placement_above_ecm``): with the
        explicit actin the actin row of a mesh with a columnar row is apical (case F: 100 Pa
        exact, 25 Pa 35 % at the first growth step) and on a two-row mesh, where it is the whole
        cell layer, middle (case D: 25 Pa exact, 100 Pa 63 %; docs/verification.md). Both cases
        have YoungsModulusBasal = -Mid and the actin on; elsewhere the import warns.
        """
        by_placement = {tuple(m.get("placements", ())): m for m in self.scenario.get("materials", [])}
        mid = by_placement.get((), {"youngs_modulus_pa": 25.0})["youngs_modulus_pa"]
        basal = by_placement.get(("basal",), {"youngs_modulus_pa": mid})["youngs_modulus_pa"]
        apical = by_placement.get(("apical",), {"youngs_modulus_pa": mid})["youngs_modulus_pa"]
        rule = ("the cell rows take YoungsModulusApical, -Mid and -Basal by their placement in the cell layer on "
                "the ECM (the row on the ECM basal, a single cell row middle); TissueFolding's cases D and F fix it "
                "with the explicit actin and -Mid = -Basal")
        if basal != mid:
            self.approximated.append(
                f"ThereIsExplicitECM = 1 (line {ecm_line}): {rule}; here -Mid and -Basal differ ({mid:g}, {basal:g} "
                "Pa), so which rows take the basal modulus is not known"
            )
        if not actin_on and apical != mid:
            self.approximated.append(
                f"ThereIsExplicitECM = 1 (line {ecm_line}) without the explicit actin: {rule}; without it, whether "
                "the apical row of a two-row mesh is middle is not known"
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
