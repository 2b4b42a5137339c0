"""One height estimate from the network's h* (with its sigma) and the depth reading h_m.

h_m, the depth at the grasp centre against the table plane (fsg.geometry.measured_height), is
within a few millimetres where the sensor saw the object's top (matte, opaque), better than the
network's head; it is wrong by centimetres where it saw through or past the object (the table
through glass, a saturated or missing reading on metal). The network's h* +- sigma decides:

- h_m within max(MIN_TOL_M, K_SIGMA * sigma) of h*: the reading agrees, the two are combined by
  inverse variance (h_m with MEAS_SIGMA_M), which is almost h_m (source "measured");
- otherwise, or h_m missing: h* (source "predicted").

A model without a height head (the GG-CNN2 baselines) reports h* = h_m, which passes unchanged.
K_SIGMA = 1 and MIN_TOL_M = 10 mm were chosen on the training world's validation split (180
random-world scenes of data/train5, session 5's FSG: height MAE 18.6 mm from h* alone, 15.8 mm
fused; h_m alone 22.0 mm); the test and out-of-distribution sets played no part. Heights in
metres above the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

K_SIGMA = 1.0
MIN_TOL_M = 0.010
MEAS_SIGMA_M = 0.003


@dataclass(frozen=True)
class FusedHeight:
    """height_m: the estimate (m above the table); sigma_m: its 1-sigma spread (NaN if unknown);
    source: "measured" (h_m agreed with h* and dominates) or "predicted" (h* alone)."""

    height_m: float
    sigma_m: float
    source: str


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def fuse_height(h_pred: float, h_sigma: float | None, h_meas: float | None, k_sigma: float = K_SIGMA,
                min_tol_m: float = MIN_TOL_M, meas_sigma_m: float = MEAS_SIGMA_M) -> FusedHeight:
    """The module's rule. h_pred must be finite; h_sigma / h_meas may be None or NaN (missing)."""
    if not _finite(h_pred):
        raise ValueError(f"predicted height h* must be finite, got {h_pred}")
    sigma = float(h_sigma) if _finite(h_sigma) and h_sigma > 0 else float("nan")
    if not _finite(h_meas):
        return FusedHeight(float(h_pred), sigma, "predicted")
    tol = max(min_tol_m, k_sigma * sigma) if math.isfinite(sigma) else min_tol_m
    if abs(h_meas - h_pred) > tol:
        return FusedHeight(float(h_pred), sigma, "predicted")
    if not math.isfinite(sigma):
        return FusedHeight(float(h_meas), meas_sigma_m, "measured")
    if sigma ** 2 == 0.0:  # a sigma so small its square underflows: the limit of the weighting, h* itself
        return FusedHeight(float(h_pred), sigma, "measured")
    wp, wm = 1.0 / sigma ** 2, 1.0 / meas_sigma_m ** 2
    h = (wp * h_pred + wm * h_meas) / (wp + wm)
    return FusedHeight(float(h), float(math.sqrt(1.0 / (wp + wm))), "measured")
