"""Experiments on a model: natural frequencies and endpoint stiffness ellipses."""
