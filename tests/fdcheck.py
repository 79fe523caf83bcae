"""Float64 central differences: the reference every model gradient is checked against."""

import jax
import jax.numpy as jnp
import numpy as np


def central_difference(f, x, eps=1e-6):
    """Return d f / d x by central differences, shape f(x).shape + x.shape (float64)."""
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in np.ndindex(x.shape):
        dx = np.zeros_like(x)
        dx[i] = eps
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * eps))
    out = np.stack(cols, axis=-1)
    return out.reshape(out.shape[:-1] + x.shape)


def assert_grad_matches_fd(f, x, *, eps=1e-6, rtol=1e-6, atol=1e-9):
    """Compare jax.grad of a scalar f with float64 central differences, coordinate by coordinate."""
    x = np.asarray(x, dtype=np.float64)
    grad = np.asarray(jax.jit(jax.grad(f))(jnp.asarray(x)))
    f_jit = jax.jit(f)
    fd = central_difference(lambda p: float(f_jit(jnp.asarray(p))), x, eps)
    np.testing.assert_allclose(grad, fd, rtol=rtol, atol=atol)
