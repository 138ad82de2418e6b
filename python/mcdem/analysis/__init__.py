"""Small analysis helpers (a leaf layer: numpy and scipy only, usable from every layer)."""

from .stats import block_mean, blocking_error, linear_fit, nrmse, optimal_scale, ratio_mean

__all__ = ["block_mean", "blocking_error", "linear_fit", "nrmse", "optimal_scale", "ratio_mean"]
