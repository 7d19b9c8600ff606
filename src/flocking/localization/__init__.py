"""WSN range localization (paper Section 5.2): ranging model, estimators, bound, layouts.

Usable on its own, in 2D and 3D::

    import numpy as np
    from flocking.localization import paper_room_layout, simulate_ranges, RangingModel
    from flocking.localization import paper_estimate, nls_estimate, crlb_rmse

    lay = paper_room_layout(sigma=0.1)
    rng = np.random.default_rng(0)
    x = np.array([4.0, 3.0, 1.5])
    r = simulate_ranges(x, lay.anchors, lay.sigmas, RangingModel(), rng).ranges[0]
    paper_estimate(lay.anchors, r).position, nls_estimate(lay.anchors, r, lay.sigmas).position
    crlb_rmse(lay.anchors, x, lay.sigmas)

Plotting (:mod:`.plots`), files (:mod:`.io`) and the command (:mod:`.cli`) are imported
on demand and not re-exported here.
"""

from .bounds import crlb_rmse, fisher_information
from .errors import LocalizationError
from .geometry import check_anchors
from .layouts import (
    BUILTIN_LAYOUTS,
    Layout,
    LayoutError,
    box_layout,
    builtin_layout,
    floor_2d_layout,
    layout_from_dict,
    layout_to_toml,
    make_layout,
    paper_room_layout,
)
from .least_squares import LOSSES, lls_estimate, nls_estimate
from .montecarlo import (
    METHODS,
    MapResult,
    MethodSummary,
    MonteCarloConfig,
    MonteCarloResult,
    error_map,
    estimate,
    run_monte_carlo,
    sample_positions,
)
from .paper_estimator import (
    DEFAULT_OMEGA_DEG,
    DEFAULT_PHI_DEG,
    DEFAULT_THETA_DEG,
    SUPPLEMENT_CENTRE_DEG,
    SubsetEvaluation,
    evaluate_subsets,
    included_angle_cosines,
    paper_estimate,
    subset_indices,
)
from .ranging import (
    SPEED_OF_LIGHT,
    BroadcastPacket,
    RangeBatch,
    RangeReading,
    RangingModel,
    ReferenceNode,
    range_from_tof,
    receive_broadcast,
    simulate_ranges,
)
from .result import Estimate

__all__ = [
    "BUILTIN_LAYOUTS",
    "DEFAULT_OMEGA_DEG",
    "DEFAULT_PHI_DEG",
    "DEFAULT_THETA_DEG",
    "LOSSES",
    "METHODS",
    "SPEED_OF_LIGHT",
    "SUPPLEMENT_CENTRE_DEG",
    "BroadcastPacket",
    "Estimate",
    "Layout",
    "LayoutError",
    "LocalizationError",
    "MapResult",
    "MethodSummary",
    "MonteCarloConfig",
    "MonteCarloResult",
    "RangeBatch",
    "RangeReading",
    "RangingModel",
    "ReferenceNode",
    "SubsetEvaluation",
    "box_layout",
    "builtin_layout",
    "check_anchors",
    "crlb_rmse",
    "error_map",
    "estimate",
    "evaluate_subsets",
    "fisher_information",
    "floor_2d_layout",
    "included_angle_cosines",
    "layout_from_dict",
    "layout_to_toml",
    "lls_estimate",
    "make_layout",
    "nls_estimate",
    "paper_estimate",
    "paper_room_layout",
    "range_from_tof",
    "receive_broadcast",
    "run_monte_carlo",
    "sample_positions",
    "simulate_ranges",
    "subset_indices",
]
