"""Checks every stability case makes on a state: finite, no inverted element, step control."""

from __future__ import annotations

import numpy as np


def assert_healthy(model, state, *, min_det: float = 0.0) -> tuple[float, float]:
    """No NaN or inf in the positions or Fg, and det F, det Fe > min_det at every Gauss point
    (the engine-neutral bespoke kernels on the spec's 6-point rule); returns (min det F, min det Fe)."""
    assert np.all(np.isfinite(state.positions_um)), "non-finite node positions"
    assert np.all(np.isfinite(state.growth_gradients)), "non-finite growth gradients"
    f = model.fields(state.positions_um, state.growth_gradients)
    assert np.all(np.isfinite(f.cauchy_stress_pa)), "non-finite stress"
    det_f, det_fe = float(f.min_det_f.min()), float(f.min_det_fe.min())
    assert det_f > min_det and det_fe > min_det, f"inverted element: min det F {det_f}, min det Fe {det_fe}"
    return det_f, det_fe
