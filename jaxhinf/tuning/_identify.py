"""S3's closed-loop models: ``M_ry`` [R (6)] and ``M_ru`` [R (7)] from one normal experiment."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._errors import InputError
from .._result import result
from ._arx import butter_lowpass, fit_arx, lfilter, simulate_arx
from ._closed_loop import ClosedLoopData
from ._idda_options import regressor_structure
from ._nn import PAD, NNModel, train_narx


@result
class ClosedLoopModels:
    """The NN closed-loop models of one iteration ([R] S3).

    What :func:`identify_closed_loop` returns; :func:`estimate_sensitivities` filters the
    perturbed references through ``model_y`` and ``model_u``.

    Attributes
    ----------
    model_y : NNModel or ARXModel
        ``M_ry`` [R (6)], an :class:`NNModel` (or :class:`ARXModel`).
    model_u : NNModel or ARXModel
        ``M_ru`` [R (7)], the same kind.
    error_y : jax.Array, shape (n_iter + 1,)
        ILC training-error norms of ``M_ry`` ([R] Fig. 2).
    error_u : jax.Array, shape (n_iter + 1,)
        The same for ``M_ru``.

    See Also
    --------
    identify_closed_loop : the function that returns it.
    NNModel : the kind of ``model_y`` and ``model_u`` with ``model="nn"``.
    ARXModel : their kind with ``model="arx"``.
    train_narx : the training of each NN model.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> r = tuning.paper_reference()[:300]
    >>> d = tuning.run_closed_loop(plants.trms_vertical(), [0.012, 0.001], r)
    >>> m = tuning.identify_closed_loop(d, jax.random.PRNGKey(0))  # M_ry (6) and M_ru (7)
    >>> type(m.model_y).__name__, type(m.model_u).__name__, m.error_y.shape, m.error_u.shape
    ('NNModel', 'NNModel', (5,), (5,))
    """

    _summary = ("error_y", "error_u")

    model_y: NNModel
    model_u: NNModel
    error_y: jax.Array
    error_u: jax.Array


def _padded(x, rest):
    return jnp.concatenate([jnp.full(PAD, rest, x.dtype), x])


def identify_closed_loop(
    data: ClosedLoopData,
    key: jax.Array,
    *,
    n_hidden: int = 6,
    n_iter: int = 4,
    Q: float = 0.0005,
    mode: str = "series",
    structure: str | tuple = "paper",
    scaling: str = "none",
    model: str = "nn",
    prefilter: float | None = None,
) -> ClosedLoopModels:
    """Train ``M_ry`` and ``M_ru`` on one normal experiment ([R] S3, Sec. III-B, V-A).

    ``model="nn"`` (the paper's [1]_) trains the NARX networks [R (9)] by norm-optimal ILC;
    ``model="arx"`` (beyond the paper) fits linear ARX models with the same regressors by
    least squares, optionally on data prefiltered by a Butterworth low-pass (see
    :class:`ARXModel`): deterministic, and on the twin rotor its gradient stays right
    near the optimum where the NN's does not.

    The loop is at rest before ``k = 0`` (``y = y(0)``, ``r = y(0)``, ``u = u_init``); these rest
    values pad the regressors.

    Parameters
    ----------
    data : ClosedLoopData
        The normal experiment.
    key : jax.Array
        Key of the hidden-weight initialization (split between the two models).
    n_hidden : int, optional
        Hidden neurons (paper: 6). Default 6.
    n_iter : int, optional
        ILC iterations [R (18)]. Default 4.
    Q : float, optional
        Increment penalty of [R (12)] (paper: 0.0005). Default 0.0005.
    mode : {"series", "parallel"}, optional
        ``"series"`` (the paper's, the default) or ``"parallel"`` (free-run training), see
        :func:`train_narx`.
    structure : {"paper", "extended"} or tuple, optional
        Regressors, ``"paper"`` (the default; [R] Sec. V-A: 2 past outputs, ``M_ry`` one
        reference lag, ``M_ru`` two), ``"extended"`` (4 past outputs and 4 reference lags, the
        order of the twin-rotor loop) or a tuple ``(n_out, r_lags of M_ry, r_lags of M_ru)``.
    scaling : {"none", "standard"}, optional
        ``"none"`` (the default; physical units, the paper's) or ``"standard"``, see
        :func:`train_narx`.
    model : {"nn", "arx"}, optional
        The kind of the two models: NARX networks or linear ARX models. Default ``"nn"``.
    prefilter : float or None, optional
        ``None`` (the default) or the cutoff (fraction of the Nyquist frequency) of the
        4th-order Butterworth low-pass applied to ``r``, ``y`` and ``u`` before the fit
        (``"arx"``; for ``"nn"`` it filters the training data the same way).

    Returns
    -------
    models : ClosedLoopModels
        ``model_y`` (``M_ry``), ``model_u`` (``M_ru``) and their training-error histories,
        ``(n_iter + 1,)`` each; for ``"arx"`` the error fields hold one entry, the free-run
        (simulation) error norm.

    See Also
    --------
    train_narx : the training of one NN model.
    ClosedLoopModels : the result's fields.
    estimate_sensitivities : what the models are for.
    ModelOptions : these settings as IDDA's option group.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       (6)–(7), (9)–(18), Sec. V-A.

    Examples
    --------
    >>> import jax
    >>> from jaxhinf import plants, tuning
    >>> r = tuning.paper_reference()[:300]
    >>> d = tuning.run_closed_loop(plants.trms_vertical(), [0.012, 0.001], r)
    >>> m = tuning.identify_closed_loop(d, jax.random.PRNGKey(0))
    >>> m.error_y.shape, bool(m.error_y[-1] <= m.error_y[0])
    ((5,), True)
    """
    ky, ku = jax.random.split(key)
    y0 = data.y[0]
    structure = regressor_structure(structure)
    if model not in ("nn", "arx"):
        raise InputError(f"model must be 'nn' or 'arx', got {model!r}")
    n_out, ry, ru = structure
    filt = None if prefilter is None else butter_lowpass(prefilter)
    if model == "arx":
        my = fit_arx(data.y, data.r, y0, y0, r_lags=ry, n_out=n_out, prefilter=filt)
        mu = fit_arx(data.u, data.r, data.u_init, y0, r_lags=ru, n_out=n_out, prefilter=filt)
        ey = jnp.linalg.norm(simulate_arx(my, data.r) - data.y)[None]
        eu = jnp.linalg.norm(simulate_arx(mu, data.r) - data.u)[None]
        return ClosedLoopModels(my, mu, ey, eu)
    if filt is not None:
        data = data._replace(
            r=y0 + lfilter(*filt, data.r - y0),
            y=y0 + lfilter(*filt, data.y - y0),
            u=data.u_init + lfilter(*filt, data.u - data.u_init),
        )
    r = _padded(data.r, y0)
    opts = {
        "n_out": n_out,
        "n_hidden": n_hidden,
        "n_iter": n_iter,
        "Q": Q,
        "mode": mode,
        "scaling": scaling,
    }
    ty = train_narx(_padded(data.y, y0), r, ky, r_lags=ry, **opts)
    tu = train_narx(_padded(data.u, data.u_init), r, ku, r_lags=ru, **opts)
    return ClosedLoopModels(ty.model, tu.model, ty.error_history, tu.error_history)
