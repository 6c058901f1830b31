"""Golden-section search for a maximum, elementwise over a batch of brackets."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

INV_PHI = 0.6180339887498949  # 1 / golden ratio


def golden_section_max(
    fun: Callable[[jax.Array], jax.Array], a: ArrayLike, b: ArrayLike, n_steps: int
) -> tuple[jax.Array, jax.Array]:
    """Maximize ``fun`` on every bracket ``[a, b]`` (arrays of one shape) by golden sections.

    ``fun`` maps an array of points of that shape to values of that shape. Each step shrinks
    the brackets by ``0.618`` at the cost of one call. Returns ``(x, f)``: the better of the
    two final interior points and its value. Finds the maximum of a unimodal function on the
    bracket; the callers make the brackets unimodal (a grid that resolves the peaks).

    Returns
    -------
    x, f : jax.Array
        The maximizer and the maximum of each bracket, of the brackets' shape.

    See Also
    --------
    peak_gain : refines the grid peaks of ``sigma_max`` with it.
    segment_setup : the first estimate of a segment's peak, refined with it.
    jaxhinf.local_peak : the inter-grid peak of local models, refined with it.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from jaxhinf.kernels import golden_section_max
    >>> x, f = golden_section_max(lambda x: -(x - 0.3) ** 2, jnp.zeros(2), jnp.array([1.0, 2.0]), 60)
    >>> jnp.round(x, 6).tolist(), (jnp.round(f, 9) + 0.0).tolist()  # + 0.0: no -0.0
    ([0.3, 0.3], [0.0, 0.0])
    """
    c = b - INV_PHI * (b - a)
    d = a + INV_PHI * (b - a)

    def step(state, _):
        a, b, c, d, fc, fd = state
        left = fc > fd  # the maximum lies in [a, d]
        a2 = jnp.where(left, a, c)
        b2 = jnp.where(left, d, b)
        c2 = jnp.where(left, b2 - INV_PHI * (b2 - a2), d)
        d2 = jnp.where(left, c, a2 + INV_PHI * (b2 - a2))
        fx = fun(jnp.where(left, c2, d2))
        return (a2, b2, c2, d2, jnp.where(left, fx, fd), jnp.where(left, fc, fx)), None

    state = (a, b, c, d, fun(c), fun(d))
    (_, _, c, d, fc, fd), _ = jax.lax.scan(step, state, None, length=n_steps)
    better_c = fc >= fd
    return jnp.where(better_c, c, d), jnp.where(better_c, fc, fd)
