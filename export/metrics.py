"""The paper's metrics for the build side: one home, toloc_edge.metrics (numpy, torch-free), re-exported here."""

from toloc_edge.metrics import (
    LE_PERCENTILES,
    RECALL_ETAS_M,
    RECALL_KS,
    SR_THRESHOLDS_M,
    localization_error_percentiles,
    localization_errors_m,
    localization_report,
    recall_at_k,
    success_rate,
    top_k_indices,
)

__all__ = [
    "LE_PERCENTILES",
    "RECALL_ETAS_M",
    "RECALL_KS",
    "SR_THRESHOLDS_M",
    "localization_error_percentiles",
    "localization_errors_m",
    "localization_report",
    "recall_at_k",
    "success_rate",
    "top_k_indices",
]
