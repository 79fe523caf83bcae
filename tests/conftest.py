"""Test-wide settings.

x64 is enabled for the whole suite: gradients are checked against float64 central differences and
round trips to 1e-9 px, which float32 cannot resolve. The library itself works in either precision.
"""

import jax

jax.config.update("jax_enable_x64", True)
