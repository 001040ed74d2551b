"""Experiments on a model: natural frequencies (and, later, endpoint stiffness)."""
