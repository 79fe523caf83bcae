"""Test-wide settings.

x64 is enabled for the whole suite: gradients are checked against float64 central differences and
round trips to 1e-9 px, which float32 cannot resolve. The library itself works in either precision.

Tests that run the CLI in-process turn on JAX's persistent compilation cache; it goes to a
temporary folder of the session, never the user's cache directory.
"""

import jax
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(autouse=True, scope="session")
def _wdopt_cache_dir(tmp_path_factory):
    patch = pytest.MonkeyPatch()
    patch.setenv("WDOPT_CACHE_DIR", str(tmp_path_factory.mktemp("wdopt-cache")))
    yield
    patch.undo()
