"""Gaussian-process disturbance models (Sec. 5.2 and 7 of the paper)."""

from .posterior import GaussianProcess, se_kernel

__all__ = ["GaussianProcess", "se_kernel"]
