"""The model's parameter vector ``p``: the per-corner design ``[Kf, Kr, Cf, Cr]``, then
the vehicle's numbers and its parts' (:data:`NUMBER_NAMES`), all symbolic in the model's
functions. A design with the rebound ratios ``Rf, Rr`` maps onto the same vector
(:func:`design_params`), so the model is the same whichever variables are free.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from halfcar_opt.config.config import VehicleConfig
from halfcar_opt.model.parts import PART_PARAMS
from halfcar_opt.names import N_DESIGN, RATIO_NAMES, design_names

#: The vehicle's numbers in the parameter vector, after the design (SI; a rigid model
#: ignores the wheel and tyre entries).
VEHICLE_PARAMS: tuple[str, ...] = ("mass", "Iyy", "Lf", "Lr", "muf", "mur", "kt", "ct")
#: Every number of the parameter vector after the design: the vehicle's, then its
#: parts' (:data:`~halfcar_opt.model.parts.PART_PARAMS`).
NUMBER_NAMES: tuple[str, ...] = (*VEHICLE_PARAMS, *PART_PARAMS)
NV = len(NUMBER_NAMES)

#: Where a design's rebound ratios ``Rf, Rr`` go in the numbers.
_RATIO_AT = {k: NUMBER_NAMES.index(n) for k, n in zip(RATIO_NAMES, ("rho_f", "rho_r"),
                                                      strict=True)}


def design_params(p: Any, v: Any) -> Any:
    """The model's parameter vector ``[Kf, Kr, Cf, Cr, numbers]`` of a design ``p`` and
    the numbers ``v`` (:data:`NUMBER_NAMES`), numeric or symbolic. A design with ``Rf,
    Rr`` (:func:`~halfcar_opt.names.design_names`) sets the dampers' rebound ratios in
    place of the vehicle's."""
    names = design_names(int(p.shape[0]))
    if isinstance(p, np.ndarray) and isinstance(v, np.ndarray):
        v = v.copy()
        for k in names[N_DESIGN:]:
            v[_RATIO_AT[k]] = p[names.index(k)]
        return np.concatenate([p[:N_DESIGN], v])
    vs = ca.vertsplit(ca.vertcat(v)) if not isinstance(v, np.ndarray) else list(v)
    for k in names[N_DESIGN:]:
        vs[_RATIO_AT[k]] = p[names.index(k)]
    return ca.vertcat(p[:N_DESIGN], *vs)


def vehicle_numbers(v: VehicleConfig) -> np.ndarray:
    """:data:`VEHICLE_PARAMS` of a vehicle as a vector (SI; absent wheel data as 0)."""
    return np.array([float(getattr(v, k) or 0.0) for k in VEHICLE_PARAMS])
