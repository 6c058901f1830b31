"""The AVIS study's model-based part: the plant, the controller, the weights, the nominal
model, the dual-Youla set and the truth ``||Delta_o||_inf`` ([O14] Secs. II, IV).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import numpy as np

from ..._errors import InputError, stage
from ..._hinf import hinf_norm
from ..._system._interconnect import append, series
from .._dual_youla import dual_youla
from .._four_block import criterion
from .._nominal import control_relevant_fit
from .._procedure4 import DualYoulaExperiment, closed_loop_experiment
from .._reduction import balanced_truncation
from .._util import gain, inverse

if TYPE_CHECKING:  # plants is imported lazily, where the set-up is built
    from ...plants._avis._params import AVISParams

PAPER_TABLE_I = {"C_exp": (14.3, 16.3), "C_NP": (1.87, float("inf")), "C_RP": (4.8, 5.02)}
"""[O14] Table I as published: ``(J(P^, C), J_WC(P, C))`` per controller.

``C_exp`` is the experimental controller, ``C_NP`` the H-infinity-optimal one for the model
``P^`` and ``C_RP`` the robust one for the model set; ``J`` is the criterion [O14 (7)],
``J_WC`` its worst case over the dual-Youla set [O14 (26)-(28)]. The report of
:func:`write_avis_report` prints the study's values beside these.

See Also
--------
:func:`write_avis_report`
    Table I of a study, beside these figures.
:func:`avis_study`
    The study whose report compares with them.
:func:`robust_synthesis`
    How the study computes ``C_RP``.

Examples
--------
>>> from jaxhinf import robust
>>> robust.PAPER_TABLE_I["C_RP"]
(4.8, 5.02)
"""

#: what the figures and the report call the two channels of ``Delta_o`` (the paper's z
#: translation and phi rotation of the 2x2 (z, phi) loop)
CHANNELS = ("z", "phi")
#: the channels in TeX, for the figures
TEX = {"z": "z", "phi": r"\phi"}
QUICK_LINE = "Quick run (--quick): small sizes, not the paper's figures"
#: what this study estimates, named apart from the unweighted Delta_o (W = V = I) that the
#: Procedure 4 of ``jaxhinf campaign`` estimates
WEIGHTED = "the weighted Delta_o (29): dual-Youla set of (P^, C_exp) with W, V of Sec. II-C"


def weights(C, dt):
    """``W, V`` of Sec. II-C for the 2x2 loop: ``W1 = I``, ``W2 = diag(19.9, 11.75) C^exp``."""
    W2 = series(C, gain(np.diag([19.9, 11.75]), dt))
    I2 = gain(np.eye(2), dt)
    return append(W2, I2), append(inverse(W2), I2)


def nominal_model(P_o, C, W, V, order=8, fit="control_relevant"):
    """``(P^, description, status)``: the control-relevant fit (25), or AB09AD truncation."""
    if fit == "control_relevant":
        # a 200-point grid and a short refinement: a few seconds instead of about 2 minutes
        # for the default settings (the Lawson rounds trade the least-squares error for the
        # peak)
        res = control_relevant_fit(P_o, C, W, V, order, n_grid=200, max_nfev=4,
                                          n_lawson=1)  # fmt: skip
        return res.P_hat, (f"control-relevant fit (25), order {res.order}, weighted grid error "
                           f"{res.weighted_error:.4g}"), "; ".join(res.notes) or res.status_name  # fmt: skip
    if fit == "balanced":
        return balanced_truncation(P_o, order), f"balanced truncation (AB09AD), order {order}", "ok"
    raise InputError(f"fit must be 'control_relevant' or 'balanced', got {fit!r}")


def avis_setup(
    order: int = 8, fit: str = "control_relevant", params: AVISParams | None = None
) -> dict:
    """Everything model-based of the AVIS study (no data yet): the truth the estimates meet.

    The 2x2 (z, phi) AVIS model as the true plant ``P_o``, ``C^exp``, the weights
    ``W = diag(W2, W1^-1)``, ``V = diag(W2^-1, W1)`` with ``W1 = I``,
    ``W2 = diag(19.9, 11.75) C^exp`` ([O14] Sec. II-C), the nominal model ``P^`` of Step I
    [O14 (25)], the dual-Youla set [O14 (27)] and its ``Delta_o`` [O14 (29)], whose norm
    the data-driven estimates of :func:`avis_study` aim at [1]_.

    Parameters
    ----------
    order : int, optional
        Order of the nominal model ``P^`` (Step I). Default 8.
    fit : {"control_relevant", "balanced"}
        The nominal model: the control-relevant fit [O14 (25)] (:func:`control_relevant_fit`,
        on a 200-point grid with a short refinement) or balanced truncation (SLICOT AB09AD).
        Default ``"control_relevant"``.
    params : AVISParams or None, optional
        The set-up's figures (:func:`jaxhinf.plants.avis`); the published ones by default
        (``None``).

    Returns
    -------
    setup : dict
        ``P_o`` (the 2x2 (z, phi) AVIS model), ``C`` (``C^exp``), ``W``, ``V`` ([O14]
        Sec. II-C), ``P_hat``, ``fit`` (its description) and ``fit_status`` (``"ok"`` or the
        fit's notes), ``model_set`` (the dual-Youla set [O14 (27)], a :class:`DualYoula`),
        ``delta`` (``Delta_o`` [O14 (29)]), ``truth`` (its :class:`~jaxhinf.HinfResult` by
        SLICOT AB13DD), ``J_true`` and ``J_nominal`` (the criterion [O14 (7)] of ``P_o`` and
        ``P^`` with ``C^exp``).

    See Also
    --------
    avis_study : the data-driven estimates of ``||Delta_o||_inf`` around this set-up.
    write_avis_report : [O14] Table I and the figures of a study built on it.
    jaxhinf.plants.avis : the true plant ``P_o``.
    dual_youla : the model set and ``Delta_o``.
    control_relevant_fit : the nominal model ``P^``.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Secs. II-C, IV, (7), (25)-(29).

    Examples
    --------
    >>> from jaxhinf import robust
    >>> s = robust.avis_setup(fit="balanced")
    >>> s["P_o"].n_states, s["P_hat"].n_states, s["delta"].n_states
    (50, 8, 66)
    >>> round(float(s["truth"].gamma), 4), round(float(s["truth"].frequency_hz), 1)
    (2.2493, 135.1)
    """
    from ... import plants

    with stage("the AVIS model P_o and C_exp"):
        P_o = plants.avis(params, output="zphi")
        C = plants.avis_controller("zphi")
        W, V = weights(C, P_o.dt)
    with stage("nominal model P^ (25)"):
        P_hat, fit, fit_status = nominal_model(P_o, C, W, V, order, fit)
    with stage("dual-Youla set (27) and Delta_o (29)"):
        model_set = dual_youla(P_hat, C, W, V)
        delta = model_set.delta_from_plant(P_o)
    with stage("||Delta_o||_inf by SLICOT AB13DD (checked against the frequency response)"):
        truth = hinf_norm(delta)
    return {
        "P_o": P_o, "C": C, "W": W, "V": V, "P_hat": P_hat, "fit": fit,
        "fit_status": fit_status, "model_set": model_set,
        "delta": delta, "truth": truth,
        "J_true": float(criterion(P_o, C, W, V).value),
        "J_nominal": float(model_set.nominal.value),
    }  # fmt: skip


def study_experiment(s, noise_std, seed):
    """Procedure 4 on the set-up ``s``: the closed loop with sensor noise ``noise_std``."""
    loop = closed_loop_experiment(s["P_o"], s["C"], noise_std=noise_std,
                                         key=jax.random.key(seed))  # fmt: skip
    return DualYoulaExperiment(s["P_hat"], s["C"], loop, model_set=s["model_set"])
