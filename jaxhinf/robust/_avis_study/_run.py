"""The AVIS study's estimates: the FRF grid, local models with the KYP peak, Procedure 2 and
Lanczos, every experiment through the closed loop of Procedure 4 ([O14] Sec. V).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from ..._checks import check_positive_int
from ..._errors import InputError, stage
from ..._hinf import METHOD_WORDS, finite_time_norm
from ..._local._fit import lrm
from ..._local._frf import h1
from ..._local._global import hinf_from_local_models
from ..._power._functional import power_iteration
from ..._power._result import STATUS_MESSAGES
from ..._signals import dft, multisine, split_periods
from ..._simulate import simulate
from ..._status import Status
from ._setup import WEIGHTED, avis_setup, study_experiment

#: The paper's sizes (Sec. V): records of 4096 samples, 40 iterations, a multisine of 2048 x 4.
AVIS_FULL_SIZES = {"N": 4096, "n_iter": 40, "n_ms": 2048, "periods": 4}

AVIS_QUICK_SIZES = {"N": 1024, "n_iter": 10, "n_ms": 512, "periods": 3}
"""The sizes of a quick study (``avis_study(quick=True)``, ``jaxhinf avis --quick``).

Records of ``N`` samples and ``n_iter`` power iterations, and a multisine of ``n_ms`` samples
per period and ``periods`` periods; the paper's sizes ([O14] Sec. V) are 4096, 40, 2048 and 4.

See Also
--------
:func:`avis_study`
    The study these sizes shorten.

Examples
--------
>>> from jaxhinf import robust
>>> robust.AVIS_QUICK_SIZES["N"]
1024
"""


def power_convergence(res) -> dict:
    """Whether a power-iteration result converged, in words: ``status`` (the :class:`Status`
    name, never the integer code), ``converged`` and the text the report prints.

    ``res.converged`` and ``res.warnings`` when the result has them, else the status: a run
    of a fixed number of iterations (no ``rtol``) stops with ``max_iter``, which is not a
    convergence verdict; the relative change of the estimate in the last iteration is added
    as the evidence a reader can weigh.
    """
    code = int(np.asarray(res.status))
    status = str(Status.from_code(code))
    converged = getattr(res, "converged", None)
    converged = status == str(Status.CONVERGED) if converged is None else bool(np.all(converged))
    h = np.asarray(res.history, dtype=float)
    h = h[np.isfinite(h)]
    change = float(abs(h[-1] / h[-2] - 1)) if h.size > 1 and h[-2] != 0 else float("nan")
    warnings = [str(w) for w in np.atleast_1d(getattr(res, "warnings", ()) or ()) if str(w)]
    text = (f"{'yes' if converged else 'no'}: {status} ({STATUS_MESSAGES.get(code, status)}); "
            f"last change {change:.1e}")  # fmt: skip
    if warnings:
        text += "; warnings: " + ", ".join(warnings)
    return {"status": status, "converged": converged, "last_change": change,
            "warnings": warnings, "convergence": text}  # fmt: skip


def avis_study(
    *,
    quick: bool = False,
    N: int | None = None,
    n_iter: int | None = None,
    snr: float = 1e4,
    n_ms: int | None = None,
    periods: int | None = None,
    seed: int = 0,
    lmi: bool = True,
    fit: str = "control_relevant",
    log: Callable[[str], Any] | None = print,
) -> dict:
    """The AVIS uncertainty-modelling study of [O14] Secs. II, IV-VI, end to end.

    The set-up of :func:`avis_setup` (the truth ``||Delta_o||_inf`` by SLICOT), then the
    data-driven estimates of ``||Delta_o||_inf``, every experiment through the noisy closed
    loop of [O14] Procedure 4 (equations [O14 (30)-(31)]) [1]_: the FRF grid (a periodic orthogonal
    multisine, H1 over periods, [O14] Sec. V-B), local rational models of the same data with
    the KYP peak [TO (5)] [2]_, [O14] Procedure 2 (estimator [O14 (22)]) and its Lanczos
    variant. What ``jaxhinf avis`` runs.

    Parameters
    ----------
    quick : bool, optional
        Small sizes (``N = 1024``, 10 iterations, a multisine of 512 x 3), not the paper's;
        the report says so. Sizes given explicitly win. Default False.
    N : int, optional
        Samples per power-iteration experiment (default 4096, the paper's).
    n_iter : int, optional
        Power iterations (default 40, the paper's).
    snr : float, optional
        Power ratio of ``y`` to the sensor noise in the closed loop, set once from a
        noise-free experiment with a white ``u_Delta`` of the power iteration's energy.
        Default 1e4.
    n_ms, periods : int, optional
        Multisine period (default 2048) and number of periods (default 4; the first is
        dropped) of the FRF-grid experiment; the grid is every line ``1 .. n_ms/2 - 1``.
    seed : int, optional
        Seed of the noise and of the initial input. Default 0.
    lmi : bool, optional
        Certify the local-model peak with the KYP LMIs (else the level-set bound only).
        Default True.
    fit : {"control_relevant", "balanced"}
        The nominal model: the control-relevant fit [O14 (25)] or balanced truncation
        (AB09AD). Default ``"control_relevant"``.
    log : callable or None, optional
        Receives one line per step (``None``: silent). Default ``print``.

    Returns
    -------
    study : dict
        ``rows`` (one per estimate: ``method``, ``estimate``, ``error`` against
        ``||Delta_o||_inf``, ``experiments``, ``samples``, ``seconds``, ``status``,
        ``converged`` and ``convergence`` in words), ``gamma`` (the truth), ``setup``
        (:func:`avis_setup`), ``finite_time_norm``, ``options``, and the signals and results
        the figures of :func:`write_avis_report` draw.

    See Also
    --------
    write_avis_report : [O14] Table I, the figures and the report of a study.
    avis_setup : the model-based part alone.
    AVIS_QUICK_SIZES : the sizes of ``quick=True``.
    DualYoulaExperiment : the experiment on ``Delta_o`` behind every estimate.
    jaxhinf.power_iteration : [O14] Procedure 2, the main estimator.

    Notes
    -----
    Besides the H-infinity norm, the finite-time norm ``||Delta_o,N||_i2`` [O14 (12)] of the
    experiment's record length ``N`` is computed from the model
    (:func:`jaxhinf.finite_time_norm`: Lanczos on the lifted Toeplitz operator, about 0.5 s
    for the 66-state ``Delta_o`` and ``N = 4096`` after a few seconds of compilation): it is
    what [O14] Procedure 2 converges to, a little below ``||Delta_o||_inf``.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Procedures 2 and 4, (12), (22), (30)-(31), Sec. V.
    .. [2] P. Tacx and T. Oomen, "Accurate H∞-norm estimation via finite-frequency norms of
       local parametric models." (5).

    Examples
    --------
    A quick run takes about two minutes on two cores (``jaxhinf avis --quick`` runs it); the
    truth by SLICOT, the FRF grid, the local models' peak and the two power iterations:

    >>> from jaxhinf import robust
    >>> r = robust.avis_study(quick=True, log=None)  # doctest: +SKIP
    >>> [(row["method"][:14], round(row["estimate"], 2)) for row in r["rows"]]  # doctest: +SKIP
    [('SLICOT AB13DD ', 2.25), ('FRF grid (255 ', 2.21), ('LRM (N_W 8, or', 2.25),
     ('Procedure 2 (p', 2.17), ('Procedure 2 (l', 2.18)]

    The sizes a quick run uses:

    >>> robust.AVIS_QUICK_SIZES
    {'N': 1024, 'n_iter': 10, 'n_ms': 512, 'periods': 3}
    """
    sizes = {**(AVIS_QUICK_SIZES if quick else AVIS_FULL_SIZES)}
    for name, value in (("N", N), ("n_iter", n_iter), ("n_ms", n_ms), ("periods", periods)):
        if value is not None:
            sizes[name] = check_positive_int(name, value)
    N, n_iter, n_ms, periods = sizes["N"], sizes["n_iter"], sizes["n_ms"], sizes["periods"]
    if periods < 2:
        raise InputError(f"periods must be at least 2 (the first is dropped), got {periods}")
    if not snr > 0:
        raise InputError(f"snr must be > 0, got {snr}")
    log = log or (lambda message: None)
    t0 = time.perf_counter()
    s = avis_setup(fit=fit)
    dt = s["P_o"].dt
    gamma = float(s["truth"].gamma)
    log(f"P_o: {s['P_o'].n_states} states; P^: {s['fit']}; Delta_o: {s['delta'].n_states} states, "
        f"{WEIGHTED}")  # fmt: skip
    if s["fit_status"] != "ok":
        log(f"note: the nominal fit reports: {s['fit_status']}")
    how = METHOD_WORDS[s["truth"].method]
    log(f"||Delta_o||_inf = {gamma:.6g} at {float(s['truth'].frequency_hz):.2f} Hz ({how}; "
        "weighted)")  # fmt: skip
    log(f"J(P_o, C^exp) = {s['J_true']:.4g}, J(P^, C^exp) = {s['J_nominal']:.4g}, bound (28): "
        f"{s['J_nominal'] + gamma:.4g}")  # fmt: skip
    # the noise level: SNR relative to the closed-loop output of a white u_Delta
    u0 = jax.random.normal(jax.random.key(seed), (2, N))
    clean = study_experiment(s, 0.0, seed)
    _, y_clean = clean.experiment(simulate(clean.reference_filter, u0))
    noise_std = np.sqrt(np.mean(np.asarray(y_clean) ** 2, axis=-1) / snr)
    # the finite-time norm at the power iterations' N: what they converge to (model-based)
    t = time.perf_counter()
    with stage(f"finite-time norm ||Delta_o,N||_i2 at N = {N}"):
        ftn = finite_time_norm(s["delta"], N)
    finite = {"N": N, "value": ftn, "below_hinf_percent": 100 * (1 - ftn / gamma),
              "method": "jaxhinf.finite_time_norm (ARPACK Lanczos on the lifted operator)",
              "seconds": time.perf_counter() - t}  # fmt: skip
    log(f"||Delta_o,N||_i2 = {ftn:.6g} at N = {N} ({finite['below_hinf_percent']:.3g} % below "
        f"the H-infinity norm; {finite['seconds']:.1f} s)")  # fmt: skip
    rows = [{"method": f"{how} on Delta_o (model-based truth)", "estimate": gamma,
             "error": 0.0, "experiments": 0, "samples": 0, "seconds": 0.0, "status": "ok",
             "converged": True, "convergence": f"yes: {how} (Delta_o stable: "
             f"{'yes' if bool(np.all(s['truth'].stable)) else 'no'})"}]  # fmt: skip

    # FRF grid: periodic orthogonal multisine through Procedure 4, H1 over periods
    t = time.perf_counter()
    with stage("FRF grid (multisine through Procedure 4, H1)"):
        exp = study_experiment(s, noise_std, seed + 1)
        ms = multisine(n_ms, np.arange(1, n_ms // 2), n_inputs=2, n_periods=periods,
                       key=jax.random.key(seed + 2))  # fmt: skip
        y = exp(ms.u)  # (2 experiments, 2, periods n_ms)
        U = dft(split_periods(ms.u, periods)[:, 1:], ms.bins)
        Y = dft(split_periods(y, periods)[:, 1:], ms.bins)
        frf = h1(U, Y)
    grid = np.linalg.svd(np.asarray(frf.frf), compute_uv=False)[..., 0]  # sigma_max per line
    k = int(np.argmax(grid))
    f_grid = ms.bins[k] / (n_ms * dt)
    n_exp_ms = int(ms.u.shape[0])
    rows.append({"method": f"FRF grid ({ms.bins.size} lines, {periods - 1} periods, H1)",
                 "estimate": float(grid[k]), "error": float(grid[k]) / gamma - 1,
                 "experiments": n_exp_ms, "samples": n_exp_ms * periods * n_ms,
                 "seconds": time.perf_counter() - t, "frequency_hz": f_grid, "status": "ok",
                 "converged": None,
                 "convergence": "n/a: not iterative (the largest sigma_max over the grid lines)"})  # fmt: skip

    # local rational models of the same data (one period) and the certified peak
    t = time.perf_counter()
    w = 2 * np.pi * ms.bins / n_ms
    with stage("local rational models and the KYP peak (5)"):
        models = lrm(U[:, 1], Y[:, 1], 8, (2, 2, 2), frequency=w, dt=dt)
        est = hinf_from_local_models(models, method="lmi" if lmi else "fast")
    rows.append({"method": "LRM (N_W 8, orders 2/2/2, one period) + KYP peak (5)",
                 "estimate": float(est.gamma), "error": float(est.gamma) / gamma - 1,
                 "experiments": n_exp_ms, "samples": n_exp_ms * 2 * n_ms,
                 "seconds": time.perf_counter() - t, "frequency_hz": float(est.frequency_hz),
                 "certified": int(est.n_certified), **_local_convergence(est, lmi)})  # fmt: skip

    # Procedure 2 and Lanczos through Procedure 4
    runs = {}
    for method in ("paper", "lanczos"):
        t = time.perf_counter()
        with stage(f"Procedure 2 ({method}) through Procedure 4"):
            exp = study_experiment(s, noise_std, seed + 3)
            res = power_iteration(exp, u0, n_iter=n_iter, method=method, n_outputs=2, dt=dt,
                                  throw=False)  # fmt: skip
        runs[method] = res
        rows.append({"method": f"Procedure 2 ({method}), {n_iter} iterations, N = {N}",
                     "estimate": float(res.gamma), "error": float(res.gamma) / gamma - 1,
                     "experiments": int(res.n_experiments), "samples": int(res.n_samples),
                     "seconds": time.perf_counter() - t,
                     "frequency_hz": float(res.frequency_hz),
                     "error_finite_time": float(res.gamma) / ftn - 1,
                     **power_convergence(res)})  # fmt: skip
    for r in rows:
        log(f"  {r['method']}: {r['estimate']:.6g} ({r['error']:+.2%}); converged "
            f"{r['convergence']}")  # fmt: skip
    options = {"N": N, "n_iter": n_iter, "snr": snr, "n_ms": n_ms, "periods": periods,
               "seed": seed, "lmi": lmi, "fit": fit, "quick": bool(quick)}  # fmt: skip
    return {"setup": s, "rows": rows, "gamma": gamma, "noise_std": noise_std, "frf": frf,
            "N": N, "snr": snr, "options": options, "quick": bool(quick),
            "finite_time_norm": finite,
            "bins": ms.bins, "n_ms": n_ms, "grid": grid, "runs": runs, "models": models,
            "local": est, "seconds": time.perf_counter() - t0}  # fmt: skip


def _local_convergence(est, lmi) -> dict:
    """The local-model estimate's verdict: the peak model's LMI certificate (or none)."""
    k = int(np.asarray(est.bin))
    status = str(est.status_name[k])
    certified = bool(np.asarray(est.certified)[k])
    if not lmi:
        return {
            "status": status,
            "converged": None,
            "convergence": f"n/a: level-set bound, no LMI certificate (lmi=False); {status}",
        }
    text = (f"{'yes' if certified else 'no'}: the peak model's KYP bound is "
            f"{'certified' if certified else 'not certified'} ({status}); "
            f"{int(est.n_certified)} certificates")  # fmt: skip
    return {"status": status, "converged": certified, "convergence": text}
