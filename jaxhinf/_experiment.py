"""Experiments: maps ``u -> y`` on finite records, pure and vmappable when made from a model.

An experiment in jaxhinf is any callable ``u (..., q, N) -> y (..., p, N)``. Hardware is a plain
Python callable (or an ask/tell loop); :meth:`Experiment.from_system` makes a pure one from a
model, ``y = Delta u + e`` with the system at rest (the finite-time operator [O14 (13)]) and
Gaussian noise ``e`` from an explicit ``jax.random`` key.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike, DTypeLike

from . import kernels
from ._checks import check_choice, check_finite, check_positive_int, is_concrete
from ._errors import InputError, InputTypeError, ShapeError, UnstableSystemError
from ._simulate import SIMULATION_METHODS, auto_method
from ._system._statespace import StateSpace, as_statespace


@jax.tree_util.register_pytree_node_class
class Experiment:
    """A pure experiment ``u -> Delta u + e`` on records of ``N`` samples.

    The experiment of the power iterations [1]_: the finite-time operator [O14 (13)] of a model
    at rest, plus the additive output noise of [O14] Sec. III-C. Build it with
    :meth:`from_system`. Calling ``exp(u, key)`` runs one experiment per leading
    index of ``u``; ``key`` draws the noise of that call (default: the key given at
    construction, so a call without a key is deterministic). Batch over noise realizations with
    ``jax.vmap(exp, in_axes=(None, 0))(u, keys)``.

    Attributes
    ----------
    system : StateSpace
        The simulated system ``Delta``.
    N : int
        Record length.
    noise_std : jax.Array or None, shape (p,)
        Standard deviation of the white driving noise per output, or ``None``.
    snr : jax.Array or None, shape (p,)
        Signal-to-noise power ratio per output (noise scaled to each output's power), or
        ``None``.
    noise_filter : StateSpace or None
        ``H`` colouring the noise, ``e = H w`` (``None``: white).
    key : jax.Array or None
        Default noise key.
    x0 : jax.Array or None, shape (n,)
        Initial state of ``Delta`` (``None``: at rest).
    burn_in : int
        Samples of coloured noise discarded before each record (steady state).
    noise_dtype : str
        Precision the Gaussian samples are drawn in (then cast to the signals' dtype).
    method : {"scan", "lifted", "fft", "dense"}
        The simulation kernel of :func:`jaxhinf.simulate`, fixed when the experiment is built
        (inside a compiled power iteration every call runs that kernel, with no checks).
    n_inputs, n_outputs : int
        ``q`` and ``p`` of ``system`` (properties).
    noisy : bool
        Whether the experiment adds noise (``noise_std`` or ``snr`` given; a property).

    See Also
    --------
    power_iteration : the estimation that compiles with it (jitted, vmapped over the batch).
    PowerIteration : the ask/tell driver, for the real system instead of a model.
    simulate : the noise-free response that every call computes.
    jaxhinf.montecarlo.power_iteration_study : many noise realizations of a power iteration.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
       norm estimation of multivariable systems with application to robust active vibration
       isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
       (12), (13), Sec. III-C.

    Examples
    --------
    >>> import jax, jaxhinf as jh
    >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    >>> exp = jh.Experiment.from_system(g, 4)
    >>> exp(jax.numpy.array([[1.0, 0.0, 0.0, 0.0]])).tolist()
    [[0.0, 1.0, 0.5, 0.25]]
    """

    def __init__(
        self,
        system: StateSpace,
        N: int,
        noise_std: jax.Array | None,
        snr: jax.Array | None,
        noise_filter: StateSpace | None,
        key: jax.Array | None,
        x0: jax.Array | None,
        burn_in: int,
        noise_dtype: np.dtype,
        method: str = "lifted",
    ):
        self.system, self.N, self.noise_std, self.snr = system, N, noise_std, snr
        self.noise_filter, self.key, self.x0, self.burn_in = noise_filter, key, x0, burn_in
        self.noise_dtype, self.method = noise_dtype, method

    def tree_flatten(self) -> tuple[tuple[Any, ...], tuple[int, int, np.dtype, str]]:
        leaves = (self.system, self.noise_std, self.snr, self.noise_filter, self.key, self.x0)
        return leaves, (self.N, self.burn_in, self.noise_dtype, self.method)

    @classmethod
    def tree_unflatten(cls, aux: tuple[Any, ...], leaves: tuple[Any, ...]) -> Experiment:
        system, noise_std, snr, noise_filter, key, x0 = leaves
        return cls(system, aux[0], noise_std, snr, noise_filter, key, x0, *aux[1:])

    def _simulate(self, sys: StateSpace, u, x0, method: str) -> jax.Array:
        # the kernel itself: sys and u were checked when the experiment was built and called
        return kernels.simulate(sys.A, sys.B, sys.C, sys.D, u, x0, method=method)

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``q`` of ``system``."""
        return self.system.n_inputs

    @property
    def n_outputs(self) -> int:
        """Number of outputs ``p`` of ``system``."""
        return self.system.n_outputs

    @property
    def noisy(self) -> bool:
        """Whether the experiment adds output noise (``noise_std`` or ``snr`` is set)."""
        return self.noise_std is not None or self.snr is not None

    @classmethod
    def from_system(
        cls,
        sys: StateSpace,
        N: int,
        noise_std: ArrayLike | None = None,
        snr: ArrayLike | None = None,
        noise_filter: StateSpace | None = None,
        key: jax.Array | None = None,
        x0: ArrayLike | None = None,
        burn_in: int | None = None,
        noise_dtype: DTypeLike = jnp.float32,
        allow_unstable: bool = False,
        method: str = "auto",
    ) -> Experiment:
        """A pure experiment on a discrete-time model.

        Parameters
        ----------
        sys : StateSpace
            Discrete-time system ``Delta`` (``q`` inputs, ``p`` outputs).
        N : int
            Record length of every experiment.
        noise_std : array_like or None, optional
            Scalar or ``(p,)`` standard deviation of the (driving) white noise; ``0`` or
            ``None`` (the default) for none. Mutually exclusive with ``snr``.
        snr : array_like or None, optional
            Scalar or ``(p,)`` power ratio ``mean(y_clean^2) / mean(e^2)`` per output,
            evaluated on each experiment's own noise-free output (noise scales with the input,
            as for a fixed-gain sensor chain whose noise floor the user states relative to it).
        noise_filter : StateSpace or None, optional
            Stable discrete ``H`` with ``p`` inputs and ``p`` outputs; the noise is ``e = H w``
            in steady state (``burn_in`` samples discarded), ``w`` white with ``noise_std`` (or
            scaled to ``snr`` after filtering).
        key : jax.Array or None, optional
            ``jax.random`` key used when a call passes none; required for noise.
        x0 : array_like, shape (n,), optional
            Initial state of ``sys`` (default at rest: the finite-time operator [O14 (13)]).
        burn_in : int or None, optional
            Samples simulated and discarded before the coloured noise record (default ``N``).
        noise_dtype : dtype, optional
            Dtype the standard normal samples are drawn in, then cast (default float32).
            Drawing them dominates the cost of a CPU Monte Carlo study, and float32 draws cost
            about half of float64 ones while their 24-bit resolution is immaterial for noise;
            pass ``jnp.float64`` for float64 draws.
        allow_unstable : bool, optional
            Accept an unstable ``sys`` (its H-infinity norm is infinite; power iterations then
            estimate the finite-time norm [O14 (12)], which grows without bound with ``N``). By
            default an unstable system is refused.
        method : str, optional
            Simulation kernel of :func:`jaxhinf.simulate` (``"auto"``, the default: chosen from
            ``N`` and the order, here, once).

        Returns
        -------
        experiment : Experiment
            The experiment, with ``noise_std``/``snr`` broadcast to ``(p,)`` and ``method``
            resolved.

        Examples
        --------
        >>> import jax, jaxhinf as jh
        >>> g = jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]])
        >>> exp = jh.Experiment.from_system(g, 64, noise_std=0.1, key=jax.random.PRNGKey(0))
        >>> exp(jax.numpy.zeros((1, 64))).shape
        (1, 64)
        """
        sys = as_statespace(sys)
        if sys.dt is None:
            from ._errors import SampleTimeError

            raise SampleTimeError(
                "sys must be a discrete-time system; discretize it with jaxhinf.c2d"
            )
        if sys.batch_shape:
            raise ShapeError(f"sys must be a single system, got batch_shape {sys.batch_shape}")
        if not allow_unstable and sys.n_states and is_concrete(sys.A):
            radius = float(np.max(np.abs(np.linalg.eigvals(np.asarray(sys.A)))))
            if not radius < 1.0:
                raise UnstableSystemError(
                    f"sys is not stable (largest pole radius {radius:.6g}): its H-infinity norm "
                    "is infinite and the experiments' outputs grow without bound; pass "
                    "allow_unstable=True to estimate the finite-time norm (12) anyway"
                )
        N = check_positive_int("N", N)
        p = sys.n_outputs
        if noise_std is not None and snr is not None:
            raise InputError("give either noise_std or snr, not both")

        def per_output(name, value):
            shape = np.shape(value)
            if len(shape) > 1 or (len(shape) == 1 and shape[0] not in (1, p)):
                raise ShapeError(f"{name} must be a scalar or have shape ({p},), got shape {shape}")
            arr = jnp.broadcast_to(jnp.asarray(value, sys.A.dtype), (p,))
            check_finite(name, arr)
            if bool(jnp.any(arr < 0)):
                raise InputError(f"{name} must be >= 0, got {value!r}")
            return arr

        if noise_std is not None:
            if np.ndim(noise_std) == 0 and float(noise_std) == 0.0:
                noise_std = None
            else:
                noise_std = per_output("noise_std", noise_std)
        if snr is not None:
            snr = per_output("snr", snr)
            if bool(jnp.any(snr == 0)):
                raise InputError(f"snr must be > 0, got {snr!r}")
        if noise_filter is not None:
            noise_filter = as_statespace(noise_filter)
            if noise_filter.shape != (p, p) or noise_filter.dt is None:
                raise ShapeError(
                    f"noise_filter must be a discrete {p}x{p} system (p outputs in and out), "
                    f"got shape {noise_filter.shape}, dt={noise_filter.dt}"
                )
            if noise_std is None and snr is None:
                raise InputError("noise_filter needs noise_std or snr to set the noise level")
        if (noise_std is not None or snr is not None) and key is None:
            raise InputError("a noisy experiment needs an explicit key (jax.random.PRNGKey)")
        if x0 is not None:
            x0 = jnp.asarray(x0, sys.A.dtype)
            if x0.shape != (sys.n_states,):
                raise ShapeError(f"x0 must have shape ({sys.n_states},), got {x0.shape}")
            check_finite("x0", x0)
        burn_in = N if burn_in is None else check_positive_int("burn_in", burn_in, minimum=0)
        noise_dtype = jnp.dtype(noise_dtype)
        if not jnp.issubdtype(noise_dtype, jnp.floating):
            raise InputTypeError(f"noise_dtype must be a floating dtype, got {noise_dtype}")
        check_choice("method", method, SIMULATION_METHODS)
        if method == "auto":
            method = auto_method(N, sys.n_states)
        return cls(sys, N, noise_std, snr, noise_filter, key, x0, burn_in, noise_dtype.name, method)

    def noise(self, key: jax.Array, y_clean: jax.Array) -> jax.Array:
        """The noise record ``e`` added to the noise-free output ``y_clean`` (..., p, N)."""
        shape = y_clean.shape
        if self.noise_filter is None:
            e = jax.random.normal(key, shape, self.noise_dtype).astype(y_clean.dtype)
            if self.noise_std is not None:
                return self.noise_std[:, None] * e
        else:
            w = jax.random.normal(key, shape[:-1] + (self.N + self.burn_in,), self.noise_dtype)
            w = w.astype(y_clean.dtype)
            if self.noise_std is not None:
                w = self.noise_std[:, None] * w
            H = self.noise_filter
            e = self._simulate(H, w, None, auto_method(w.shape[-1], H.n_states))[
                ..., self.burn_in :
            ]
            if self.noise_std is not None:
                return e
        signal_power = jnp.mean(y_clean**2, axis=-1, keepdims=True)
        noise_power = jnp.maximum(jnp.mean(e**2, axis=-1, keepdims=True), jnp.finfo(e.dtype).tiny)
        return e * jnp.sqrt(signal_power / (self.snr[:, None] * noise_power))

    def measure(self, u: ArrayLike, outputs: ArrayLike, key: jax.Array | None = None) -> jax.Array:
        """Run experiments and read one output each: experiment ``k`` reports ``outputs[k]``.

        Same distribution as picking those channels from ``self(u, key)``, but the noise of the
        channels nobody reads is not drawn (unless a noise filter couples the outputs). The
        transposed experiments of [O14] Procedure 2 read one output each, so a batched Monte Carlo
        study draws ``(1 + q) p`` instead of ``(1 + q p) p`` noise records per iteration.

        Parameters
        ----------
        u : array_like, shape (..., k, q, N)
            Inputs of ``k`` experiments.
        outputs : array_like of int, shape (k,)
            Output channel read in each experiment.
        key : jax.Array or None, optional
            Noise key (default: the experiment's own).

        Returns
        -------
        y : jax.Array, shape (..., k, N)
            The record of output ``outputs[k]`` of experiment ``k``, noise included.

        Examples
        --------
        >>> import jax.numpy as jnp, jaxhinf as jh
        >>> g = jh.StateSpace([[0.5]], [[1.0, 0.0]], [[1.0], [2.0]], [[0.0, 0.0], [0.0, 0.0]])
        >>> exp = jh.Experiment.from_system(g, 3)
        >>> exp.measure(jnp.array([[[1.0, 0, 0], [0, 0, 0]]]), [1]).tolist()
        [[0.0, 2.0, 1.0]]
        """
        u = jnp.asarray(u)
        if u.ndim < 3 or u.shape[-2:] != (self.n_inputs, self.N):
            raise ShapeError(
                f"u must have shape (..., k, {self.n_inputs}, {self.N}), got {u.shape}"
            )
        outputs = jnp.asarray(outputs)
        if outputs.shape != u.shape[-3:-2]:
            raise ShapeError(
                f"outputs must have shape ({u.shape[-3]},) (one per experiment), got {outputs.shape}"
            )
        if self.noise_filter is not None:  # coloured noise couples the outputs: draw it all
            y = self(u, key)
            return jnp.take_along_axis(
                y, jnp.broadcast_to(outputs[:, None, None], y.shape[:-2] + (1, self.N)), -2
            )[..., 0, :]
        y = self._simulate(self.system, u, self.x0, self.method)
        y = jnp.take_along_axis(
            y, jnp.broadcast_to(outputs[:, None, None], y.shape[:-2] + (1, self.N)), -2
        )[..., 0, :]
        if not self.noisy:
            return y
        key = self.key if key is None else key
        e = jax.random.normal(key, y.shape, self.noise_dtype).astype(y.dtype)
        if self.noise_std is not None:
            return y + self.noise_std[outputs][:, None] * e
        signal_power = jnp.mean(y**2, axis=-1, keepdims=True)
        noise_power = jnp.maximum(jnp.mean(e**2, axis=-1, keepdims=True), jnp.finfo(e.dtype).tiny)
        return y + e * jnp.sqrt(signal_power / (self.snr[outputs][:, None] * noise_power))

    def __call__(self, u: ArrayLike, key: jax.Array | None = None) -> jax.Array:
        u = jnp.asarray(u)
        if u.ndim < 2 or u.shape[-2:] != (self.n_inputs, self.N):
            raise ShapeError(f"u must have shape (..., {self.n_inputs}, {self.N}), got {u.shape}")
        y = self._simulate(self.system, u, self.x0, self.method)
        if not self.noisy:
            return y
        key = self.key if key is None else key
        return y + self.noise(key, y)
