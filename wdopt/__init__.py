"""wdopt: differentiable models of vision-guided weeding machines."""

__version__ = "0.1.0"
