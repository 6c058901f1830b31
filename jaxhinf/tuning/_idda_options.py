"""The option groups of IDDA ([R] S1, Sec. IV): cost, step schedule, models, safeguard.

Each group is a frozen dataclass validated when it is made, so a mistake is named where it is
written, and hashable, so a group is part of a jit cache key. :func:`legacy_options` maps the
flat keywords of the first ``idda`` signature onto the groups (with a warning).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from .._checks import check_choice, check_positive_float, check_positive_int
from .._errors import InputError, InputTypeError, ShapeError
from ._arx import butter_lowpass
from ._nn import PAD, STRUCTURES

ARX_PREFILTER = 0.05  # x Nyquist; see ModelOptions.prefilter


def _bounds(name: str, b) -> tuple[float, float] | None:
    if b is None:
        return None
    b = tuple(float(v) for v in np.asarray(b, float).ravel())
    if len(b) != 2:
        raise ShapeError(f"{name} must be a pair (lower, upper), got {b!r}")
    if not np.all(np.isfinite(b)):
        raise InputError(f"{name} must be finite, got {b!r}")
    if not b[0] < b[1]:
        raise InputError(f"{name} must satisfy lower < upper, got lower={b[0]}, upper={b[1]}")
    return b


def _set(obj, **values) -> None:  # normalized values into a frozen dataclass
    for name, value in values.items():
        object.__setattr__(obj, name, value)


@dataclasses.dataclass(frozen=True)
class CostOptions:
    """The cost that IDDA minimizes and its constraints, [R (24)–(29)] and [R (36)–(37)].

    The criteria of the case study of [1]_ (``J1``, ``J2``), the general reduced-sensitivity
    cost, and the bounds whose quadratic penalty [R (29)] the augmented cost adds.

    Parameters
    ----------
    kind : str
        ``"J1"`` [R (36)], ``"J2"`` [R (37)] or ``"custom"`` [R (24)] with ``gamma_y`` and
        ``gamma_u``.
    alpha : float
        Weight of the sensitivity term of ``J2`` (paper: 10000).
    sensitivity_step : float or None
        Relative parameter change ``kappa`` whose output change the sensitivity terms of
        ``J2`` and ``"custom"`` weight: ``dy/d rho_h`` in [R (24), (37)] is taken as
        ``kappa rho_h dy/d rho_h`` (see :func:`cost_and_gradient`). The default 0.01 is the 1 %
        change of ``rho1`` of criterion [R (38)], so the ``J2`` term is ``alpha / 2`` times
        [R (38)]. ``None`` takes the raw derivative, [R (37)] literally: its term is then about
        ``1e8`` times larger and ``alpha = 10000`` destabilizes the loop at the first step.
    gamma_y, gamma_u : pair of float or None
        Diagonals of ``Gamma_y`` and ``Gamma_u`` for ``kind="custom"``.
    u_bounds : pair of float or None
        ``(u_min, u_max)`` constraint on ``u`` [R (28)].
    du_bounds : pair of float or None
        ``(du_min, du_max)`` constraint on ``Delta u = (u(k) - u(k-1)) / Ts`` [R (28)].

    See Also
    --------
    idda : the tuning run it configures (``cost=``).
    IDDA : the ask/tell driver it configures (``cost=``).
    cost_and_gradient : the estimated cost and gradient these settings define.
    exact_cost : the same cost on a simulated experiment, differentiable.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       (24)–(32), (36)–(39).

    Examples
    --------
    >>> from jaxhinf import tuning
    >>> c = tuning.CostOptions("J2", du_bounds=(-0.02, 0.02))
    >>> c.weights, c.du_bounds, c.constrained
    (((10000.0, 0.0), (0.0, 0.0)), (-0.02, 0.02), True)
    """

    kind: str = "J1"
    alpha: float = 1e4
    sensitivity_step: float | None = 0.01
    gamma_y: tuple[float, float] | None = None
    gamma_u: tuple[float, float] | None = None
    u_bounds: tuple[float, float] | None = None
    du_bounds: tuple[float, float] | None = None

    def __post_init__(self):
        check_choice("cost", self.kind, {"J1", "J2", "custom"})
        step = self.sensitivity_step
        if step is not None and not (
            isinstance(step, int | float | np.floating) and np.isfinite(step) and step > 0
        ):
            raise InputError(
                f"sensitivity_step must be None or a positive finite float, got {step!r}"
            )
        gy, gu = self.gamma_y, self.gamma_u
        if self.kind == "custom":
            if gy is None or gu is None:
                raise InputError('cost="custom" needs gamma_y and gamma_u (diagonals, shape (2,))')
            gy, gu = (tuple(float(g) for g in np.ravel(x)) for x in (gy, gu))
            if len(gy) != 2 or len(gu) != 2 or min(gy + gu) < 0:
                raise ShapeError(f"gamma_y and gamma_u must be two values >= 0, got {gy}, {gu}")
        _set(self, alpha=check_positive_float("alpha", self.alpha, zero=True), gamma_y=gy, gamma_u=gu,
             sensitivity_step=None if step is None else float(step),
             u_bounds=_bounds("u_bounds", self.u_bounds),
             du_bounds=_bounds("du_bounds", self.du_bounds))  # fmt: skip

    @property
    def weights(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The diagonal weights ``(gamma_y, gamma_u)`` of the cost [R (24)–(27)]."""
        if self.kind == "J1":
            return (0.0, 0.0), (0.0, 0.0)
        if self.kind == "J2":
            return (self.alpha, 0.0), (0.0, 0.0)
        return self.gamma_y, self.gamma_u

    @property
    def sensitive(self) -> bool:
        """Whether the cost has a sensitivity term (it needs second-order information)."""
        return self.weights != ((0.0, 0.0), (0.0, 0.0))

    @property
    def constrained(self) -> bool:
        """Whether a constraint [R (28)] on ``u`` or ``Delta u`` is set."""
        return self.u_bounds is not None or self.du_bounds is not None


@dataclasses.dataclass(frozen=True)
class StepOptions:
    """The update S4 and its schedules ([R] S1, [R (33)]).

    The step lengths ``gamma_j`` and penalty parameters ``p_j`` chosen in S1 of [1]_, the
    update rule of S4 and the stopping rule of S5.

    Parameters
    ----------
    method : str
        ``"sd"`` (steepest descent [R (33)]) or ``"bfgs"`` (``R_j`` of [R (3)] by BFGS).
    step_size : float
        ``gamma_0`` of ``gamma_j = step_size / (j + 1)^step_decay``.
    step_decay : float
        The exponent of ``gamma_j``.
    penalty_scale : float
        Factor of ``p_j = penalty_scale * j^penalty_growth`` (paper: 15).
    penalty_growth : float
        Exponent of ``p_j`` (paper: 0.5).
    active_set : str
        What counts as a change of the active constraint set that resets the BFGS matrix:
        ``"block"`` (the paper's: one of the four constraints of [R (29)] switches between violated
        somewhere and satisfied everywhere) or ``"sample"`` (see :func:`active_set`).
    max_iter : int
        Maximum number of updates.
    tol : float
        The ``tol_N`` of [R] S5: stop when ``||grad|| < tol``.

    See Also
    --------
    idda : the tuning run it configures (``steps=``).
    IDDA : the ask/tell driver it configures (``steps=``).
    active_set : the two definitions of ``active_set``.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       Steps S1, S4, S5, (3), (29), (33).

    Examples
    --------
    >>> from jaxhinf import tuning
    >>> s = tuning.StepOptions("bfgs", step_size=0.3, max_iter=6)
    >>> s.method, s.gamma(0), round(s.gamma(3), 4), s.penalty(4)
    ('bfgs', 0.3, 0.1306, 30.0)
    """

    method: str = "sd"
    step_size: float = 0.9
    step_decay: float = 0.6
    penalty_scale: float = 15.0
    penalty_growth: float = 0.5
    active_set: str = "block"
    max_iter: int = 20
    tol: float = 0.0

    def __post_init__(self):
        check_choice("method", self.method, {"sd", "bfgs"})
        check_choice("active_set", self.active_set, {"block", "sample"})
        _set(self, step_size=check_positive_float("step_size", self.step_size),
             step_decay=check_positive_float("step_decay", self.step_decay, zero=True),
             penalty_scale=check_positive_float("penalty_scale", self.penalty_scale, zero=True),
             penalty_growth=check_positive_float("penalty_growth", self.penalty_growth, zero=True),
             max_iter=check_positive_int("max_iter", self.max_iter, minimum=0),
             tol=check_positive_float("tol", self.tol, zero=True))  # fmt: skip

    def gamma(self, j: int) -> float:
        """The step length ``gamma_j`` of iteration ``j``."""
        return self.step_size / (j + 1) ** self.step_decay

    def penalty(self, j: int) -> float:
        """The penalty parameter ``p_j`` of iteration ``j``."""
        return self.penalty_scale * j**self.penalty_growth


def regressor_structure(structure) -> tuple:
    """``(n_out, r_lags of M_ry, r_lags of M_ru)`` from a name of ``STRUCTURES`` or a tuple."""
    if isinstance(structure, str):
        if structure not in STRUCTURES:
            raise InputError(
                f"structure must be one of {sorted(STRUCTURES)} or a tuple, got {structure!r}"
            )
        return STRUCTURES[structure]
    try:
        n_out, ry, ru = structure
        out = (int(n_out), tuple(int(v) for v in ry), tuple(int(v) for v in ru))
    except (TypeError, ValueError):
        raise InputError(
            f"structure must be a name or (n_out, r_lags_y, r_lags_u), got {structure!r}"
        ) from None
    if not (0 < out[0] <= PAD and all(0 <= v <= PAD for v in out[1] + out[2]) and out[1]
            and out[2]):  # fmt: skip
        raise InputError(f"structure lags must lie in 0..{PAD} (n_out >= 1), got {structure!r}")
    return out


@dataclasses.dataclass(frozen=True)
class ModelOptions:
    """The closed-loop models and the gradient of S3 ([R] Sec. III).

    How S3 of [1]_ identifies ``M_ry`` and ``M_ru`` from the normal experiment and turns them
    into the sensitivities and the gradient.

    Parameters
    ----------
    model : str
        ``"nn"`` (the paper's NARX networks [R (9)], trained by norm-optimal ILC
        [R (12)–(18)]) or
        ``"arx"`` (beyond the paper: linear ARX models on prefiltered data, see
        :func:`identify_closed_loop`).
    n_hidden : int
        Hidden neurons of the NNs (paper: 6).
    n_ilc : int
        ILC training iterations per model.
    Q : float
        Increment penalty of the ILC [R (12)] (paper: 0.0005).
    mode : str
        NN training, ``"series"`` or ``"parallel"`` (see :func:`train_narx`).
    structure : str, tuple or None
        Regressors, ``"paper"``, ``"extended"`` or a tuple (see :func:`identify_closed_loop`);
        ``None``: ``"paper"`` for ``"nn"``, ``"extended"`` (the twin-rotor loop's order) for
        ``"arx"``. :attr:`regressors` is the resolved tuple.
    scaling : str
        NN input scaling, ``"none"`` (the paper's) or ``"standard"``.
    prefilter : float, None or "auto"
        Low-pass cutoff (fraction of Nyquist) of the data the models are fitted to;
        ``"auto"``: none for ``"nn"``, 0.05 for ``"arx"`` (0.25 Hz at ``Ts = 0.1`` s, above the
        twin-rotor loop's bandwidth; it removes most of the noise bias of the least-squares
        fit). :attr:`cutoff` is the resolved value.
    mu_rel : float
        Reference change of [R (8)] relative to ``max|r|``, in (0, 1).
    second_order : str
        ``"model"``, ``"paper"`` or ``"none"`` (see :func:`estimate_sensitivities`).
    epsilon : float
        Scale of the larger deviation of [R (22)–(23)].
    u_sensitivity : str
        ``"model"`` (``M_ru``, the paper's) or ``"controller"`` (the known PI law and ``M_ry``).
    gradient : str
        ``"nn"`` (IDDA) or ``"exact"`` (the ``jax.grad`` baseline in the same loop; it needs
        the simulated plant).

    See Also
    --------
    idda : the tuning run it configures (``models=``).
    IDDA : the ask/tell driver it configures (``models=``).
    identify_closed_loop : the models these settings train.
    estimate_sensitivities : the sensitivities computed from them.

    References
    ----------
    .. [1] M.-B. Radac, R.-E. Precup, E. M. Petriu and S. Preitl, "Iterative data-driven
       controller tuning with actuator constraints and reduced sensitivity."
       (6)–(9), (12)–(18), (22)–(23).

    Examples
    --------
    >>> from jaxhinf import tuning
    >>> m = tuning.ModelOptions("arx")
    >>> m.regressors, m.cutoff
    ((4, (1, 2, 3, 4), (0, 1, 2, 3)), 0.05)
    """

    model: str = "nn"
    n_hidden: int = 6
    n_ilc: int = 4
    Q: float = 0.0005
    mode: str = "series"
    structure: str | tuple | None = None
    scaling: str = "none"
    prefilter: float | str | None = "auto"
    mu_rel: float = 0.01
    second_order: str = "model"
    epsilon: float = 3.0
    u_sensitivity: str = "model"
    gradient: str = "nn"

    def __post_init__(self):
        check_choice("model", self.model, {"nn", "arx"})
        check_choice("nn_mode", self.mode, {"parallel", "series"})
        check_choice("nn_scaling", self.scaling, {"none", "standard"})
        check_choice("second_order", self.second_order, {"model", "paper", "none"})
        check_choice("u_sensitivity", self.u_sensitivity, {"model", "controller"})
        check_choice("gradient", self.gradient, {"nn", "exact"})
        _ = self.regressors, self.cutoff  # validates structure and prefilter
        if not (isinstance(self.mu_rel, int | float) and 0 < self.mu_rel < 1):
            raise InputError(f"mu_rel must be in (0, 1), got {self.mu_rel!r}")
        _set(self, n_hidden=check_positive_int("n_hidden", self.n_hidden),
             n_ilc=check_positive_int("n_ilc", self.n_ilc, minimum=0),
             Q=check_positive_float("Q", self.Q), mu_rel=float(self.mu_rel),
             epsilon=check_positive_float("epsilon", self.epsilon))  # fmt: skip

    @property
    def regressors(self) -> tuple:
        """``(n_out, r_lags of M_ry, r_lags of M_ru)``, ``structure`` resolved."""
        structure = self.structure
        if structure is None:
            structure = "paper" if self.model == "nn" else "extended"
        return regressor_structure(structure)

    @property
    def cutoff(self) -> float | None:
        """The prefilter's cutoff (fraction of Nyquist) or ``None``, ``prefilter`` resolved."""
        prefilter = self.prefilter
        if isinstance(prefilter, str):
            check_choice("prefilter", prefilter, {"auto"})
            return None if self.model == "nn" else ARX_PREFILTER
        if prefilter is not None:
            butter_lowpass(prefilter)  # validates the cutoff
            prefilter = float(prefilter)
        return prefilter


@dataclasses.dataclass(frozen=True)
class SafeguardOptions:
    """What IDDA does with a step whose experiment goes wrong ([R] S2; ``"cost"`` is beyond it).

    Parameters
    ----------
    kind : str
        ``"none"`` (the paper's: every step is taken unless its experiment looks unstable) or
        ``"cost"``: a step whose measured augmented cost ``J + p_j phi`` exceeds the previous
        iterate's (at the same ``p_j``) by more than ``tol`` (relative) is halved, one
        experiment per trial. The paper's step sequences overshoot on the twin rotor when the
        gradient is accurate (the exact gradient of the constrained case destabilizes the loop
        without it).
    tol : float
        Relative cost increase tolerated (the measured cost varies with the noise; 2 % is about
        3 standard deviations of the difference of two experiments at 1 mrad on the twin rotor
        near the J1 optimum).
    y_limit : float
        ``|y|`` beyond which an experiment counts as unstable.
    max_backtracks : int
        Step halvings tried after an unstable (or rejected) experiment, and before the
        experiment for a step that leaves ``|rho2| < |rho1|``.

    See Also
    --------
    idda : the tuning run it configures (``safeguard=``).
    IDDA : the ask/tell driver it configures (``safeguard=``).
    IDDAResult : ``status`` says whether a safeguard ended the run.

    Examples
    --------
    >>> from jaxhinf import tuning
    >>> tuning.SafeguardOptions("cost", tol=0.05).max_backtracks
    8
    """

    kind: str = "none"
    tol: float = 0.02
    y_limit: float = 1.0
    max_backtracks: int = 8

    def __post_init__(self):
        check_choice("safeguard", self.kind, {"none", "cost"})
        _set(self, tol=check_positive_float("safeguard_tol", self.tol, zero=True),
             y_limit=check_positive_float("y_limit", self.y_limit),
             max_backtracks=check_positive_int("max_backtracks", self.max_backtracks,
                                               minimum=0))  # fmt: skip


# the flat keywords of the first idda signature: (group, field)
LEGACY = {
    "alpha": ("cost", "alpha"), "sensitivity_step": ("cost", "sensitivity_step"),
    "gamma_y": ("cost", "gamma_y"), "gamma_u": ("cost", "gamma_u"),
    "u_bounds": ("cost", "u_bounds"), "du_bounds": ("cost", "du_bounds"),
    "method": ("steps", "method"), "active_set": ("steps", "active_set"),
    "step_size": ("steps", "step_size"), "step_decay": ("steps", "step_decay"),
    "penalty_scale": ("steps", "penalty_scale"), "penalty_growth": ("steps", "penalty_growth"),
    "max_iter": ("steps", "max_iter"), "tol": ("steps", "tol"),
    "model": ("models", "model"), "n_hidden": ("models", "n_hidden"),
    "n_ilc": ("models", "n_ilc"), "Q": ("models", "Q"), "nn_mode": ("models", "mode"),
    "nn_structure": ("models", "structure"), "nn_scaling": ("models", "scaling"),
    "prefilter": ("models", "prefilter"), "mu_rel": ("models", "mu_rel"),
    "second_order": ("models", "second_order"), "epsilon": ("models", "epsilon"),
    "u_sensitivity": ("models", "u_sensitivity"), "gradient": ("models", "gradient"),
    "y_limit": ("safeguard", "y_limit"), "max_backtracks": ("safeguard", "max_backtracks"),
    "safeguard_tol": ("safeguard", "tol"),
}  # fmt: skip

GROUPS = {"cost": CostOptions, "steps": StepOptions, "models": ModelOptions,
          "safeguard": SafeguardOptions}  # fmt: skip


def option_group(name: str, given):
    """The group ``name`` from what was passed: a group, ``None`` (the defaults) or, for
    ``cost`` and ``safeguard``, a word that is the group's ``kind``."""
    cls = GROUPS[name]
    if given is None:
        return cls()
    if isinstance(given, str) and name in ("cost", "safeguard"):  # cost="J2", safeguard="cost"
        return cls(given)
    if not isinstance(given, cls):
        raise InputTypeError(f"{name} must be a {cls.__name__}, got {type(given).__name__}")
    return given


def legacy_options(fn: str, groups: dict, old: dict) -> dict:
    """The option groups with the flat keywords ``old`` of the first signature folded in.

    ``groups`` maps a group's name to the value passed (a group, a shorthand word for
    ``cost`` and ``safeguard``, or ``None``). Unknown keywords are a ``TypeError``, as Python's;
    known ones warn with the group to write instead.
    """
    unknown = sorted(set(old) - set(LEGACY))
    if unknown:
        raise TypeError(f"{fn}() got an unexpected keyword argument {unknown[0]!r}")
    out = {}
    for name in GROUPS:
        given = option_group(name, groups.get(name))
        cls = GROUPS[name]
        changes = {f: old[k] for k, (g, f) in LEGACY.items() if g == name and k in old}
        if changes:
            written = ", ".join(f"{f}=..." for f in changes)
            warnings.warn(
                f"{fn}: pass {', '.join(k for k in old if LEGACY[k][0] == name)} as "
                f"{name}={cls.__name__}({written}); the flat keywords are deprecated and will "
                "stop working",
                FutureWarning,
                stacklevel=3,
            )
            given = dataclasses.replace(given, **changes)
        out[name] = given
    return out
