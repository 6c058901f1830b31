"""The AVIS uncertainty-modelling study of Oomen et al. (2014), Secs. II, IV-VI, end to end.

1. The true plant ``P_o``: the 2x2 (z, phi) AVIS model (:func:`jaxhinf.plants.avis`), ``C^exp``
   of the set-up, the loop-shaping weights of Sec. II-C, ``W = diag(W2, W1^-1)``,
   ``V = diag(W2^-1, W1)`` with ``W1 = I``, ``W2 = diag(19.9, 11.75) C^exp``.
2. The nominal model ``P^`` of order 8 (Step I): a control-relevant fit (25) when
   :func:`jaxhinf.robust.control_relevant_fit` is available, else SLICOT AB09AD balanced
   truncation (discrete); the fit used is reported.
3. The dual-Youla set (27) around ``P^`` with ``C^exp``, ``Delta_o`` of (29), its H-infinity norm
   (SLICOT AB13DD: the truth), the bound (28) ``J(P_o, C^exp) <= J(P^, C^exp) + gamma``.
4. Data-driven estimates of ``gamma = ||Delta_o||_inf``, every experiment through the noisy closed
   loop of Procedure 4 (30)-(31): the FRF-grid estimate (periodic orthogonal multisine, H1 over
   periods, max of sigma_max over the dense grid, Sec. V-B), Procedure 2 (40 iterations,
   estimator (22)) and its Lanczos variant on the same experiments, and the local-model +
   finite-frequency KYP estimate (Tacx & Oomen) from the multisine data.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from .._errors import InputError, stage
from .._hinf import finite_time_norm, hinf_norm
from .._power._functional import power_iteration
from .._signals import dft, multisine, split_periods
from .._system._freqresp import freqresp
from .._system._interconnect import append, series

PAPER_TABLE_I = {"C_exp": (14.3, 16.3), "C_NP": (1.87, float("inf")), "C_RP": (4.8, 5.02)}

#: what the figures and the report call the two channels of ``Delta_o`` (the paper's z
#: translation and phi rotation of the 2x2 (z, phi) loop)
CHANNELS = ("z", "phi")
_TEX = {"z": "z", "phi": r"\phi"}
QUICK_LINE = "Quick run (--quick): small sizes, not the paper's figures"
#: what this study estimates, named apart from the unweighted Delta_o (W = V = I) that the
#: Procedure 4 of ``jaxhinf campaign`` estimates
WEIGHTED = "the weighted Delta_o (29): dual-Youla set of (P^, C_exp) with W, V of Sec. II-C"


def power_convergence(res) -> dict:
    """Whether a power-iteration result converged, in words: ``status`` (the :class:`Status`
    name, never the integer code), ``converged`` and the text the report prints.

    ``res.converged`` and ``res.warnings`` when the result has them, else the status: a run
    of a fixed number of iterations (no ``rtol``) stops with ``max_iter``, which is not a
    convergence verdict; the relative change of the estimate in the last iteration is added
    as the evidence a reader can weigh.
    """
    from .. import STATUS_MESSAGES, Status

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


def _robust():
    from .. import robust

    return robust


def weights(C, dt):
    """``W, V`` of Sec. II-C for the 2x2 loop: ``W1 = I``, ``W2 = diag(19.9, 11.75) C^exp``."""
    from ..robust._util import gain, inverse

    W2 = series(C, gain(np.diag([19.9, 11.75]), dt))
    I2 = gain(np.eye(2), dt)
    return append(W2, I2), append(inverse(W2), I2)


def nominal_model(P_o, C, W, V, order=8, fit="control_relevant"):
    """``(P^, description, status)``: the control-relevant fit (25), or AB09AD truncation."""
    from .. import robust

    if fit == "control_relevant":
        # a 200-point grid and a short refinement: a few seconds instead of about 2 minutes
        # for the default settings (the Lawson rounds trade the least-squares error for the
        # peak)
        res = robust.control_relevant_fit(P_o, C, W, V, order, n_grid=200, max_nfev=4,
                                          n_lawson=1)  # fmt: skip
        return res.P_hat, (f"control-relevant fit (25), order {res.order}, weighted grid error "
                           f"{res.weighted_error:.4g}"), res.status  # fmt: skip
    if fit == "balanced":
        from ..robust import balanced_truncation

        return balanced_truncation(P_o, order), f"balanced truncation (AB09AD), order {order}", "ok"
    raise InputError(f"fit must be 'control_relevant' or 'balanced', got {fit!r}")


def setup(order=8, fit="control_relevant", params=None):
    """Everything model-based of the study (no data yet); ``params`` as for ``plants.avis``."""
    from .. import plants, robust

    with stage("the AVIS model P_o and C_exp"):
        P_o = plants.avis(params, output="zphi")
        C = plants.avis_controller("zphi")
        W, V = weights(C, P_o.dt)
    with stage("nominal model P^ (25)"):
        P_hat, fit, fit_status = nominal_model(P_o, C, W, V, order, fit)
    with stage("dual-Youla set (27) and Delta_o (29)"):
        model_set = robust.dual_youla(P_hat, C, W, V)
        delta = model_set.delta_from_plant(P_o)
    with stage("||Delta_o||_inf by SLICOT AB13DD"):
        truth = hinf_norm(delta)
    return {
        "P_o": P_o, "C": C, "W": W, "V": V, "P_hat": P_hat, "fit": fit,
        "fit_status": fit_status, "model_set": model_set,
        "delta": delta, "truth": truth,
        "J_true": float(robust.criterion(P_o, C, W, V).value),
        "J_nominal": float(model_set.nominal.value),
    }  # fmt: skip


def _experiment(s, noise_std, seed):
    from .. import robust

    loop = robust.closed_loop_experiment(s["P_o"], s["C"], noise_std=noise_std,
                                         key=jax.random.key(seed))  # fmt: skip
    return robust.DualYoulaExperiment(s["P_hat"], s["C"], loop, model_set=s["model_set"])


def run_study(
    N=4096,
    n_iter=40,
    snr=1e4,
    n_ms=2048,
    periods=4,
    seed=0,
    lmi=True,
    fit="control_relevant",
    log=print,
    quick=False,
):
    """Run the study; returns a dict of numbers (the table rows) and the signals for figures.

    Parameters
    ----------
    N : samples per power-iteration experiment; ``n_iter`` iterations (the paper: 40).
    snr : power ratio of ``y`` to the sensor noise in the closed loop, set once from a
        noise-free experiment with a white ``u_Delta`` of the power iteration's energy.
    n_ms, periods : multisine period and number of periods (the first is dropped) of the
        FRF-grid experiment; the grid is every line ``1 .. n_ms/2 - 1``.
    lmi : certify the local-model peak with the KYP LMIs (else the level-set bound only).
    fit : the nominal model, ``"control_relevant"`` (25) or ``"balanced"`` (AB09AD).
    quick : only recorded (the report says so): the caller chose small sizes.

    Besides the H-infinity norm, the finite-time norm ``||Delta_o,N||_i2`` (12) of the
    experiment's record length ``N`` is computed from the model
    (:func:`jaxhinf.finite_time_norm`: Lanczos on the lifted Toeplitz operator, about 0.5 s
    for the 66-state ``Delta_o`` and ``N = 4096`` after a few seconds of compilation): it is
    what Procedure 2 converges to, a little below ``||Delta_o||_inf``.
    """
    from .._local._fit import lrm
    from .._local._frf import h1
    from .._local._global import hinf_from_local_models

    t0 = time.perf_counter()
    s = setup(fit=fit)
    dt = s["P_o"].dt
    gamma = float(s["truth"].gamma)
    log(f"P_o: {s['P_o'].n_states} states; P^: {s['fit']}; Delta_o: {s['delta'].n_states} states, "
        f"{WEIGHTED}")  # fmt: skip
    if s["fit_status"] != "ok":
        log(f"note: the nominal fit reports: {s['fit_status']}")
    log(f"||Delta_o||_inf = {gamma:.6g} at {float(s['truth'].frequency_hz):.2f} Hz (SLICOT AB13DD; "
        "weighted)")  # fmt: skip
    log(f"J(P_o, C^exp) = {s['J_true']:.4g}, J(P^, C^exp) = {s['J_nominal']:.4g}, bound (28): "
        f"{s['J_nominal'] + gamma:.4g}")  # fmt: skip
    # the noise level: SNR relative to the closed-loop output of a white u_Delta
    u0 = jax.random.normal(jax.random.key(seed), (2, N))
    from .._simulate import simulate

    clean = _experiment(s, 0.0, seed)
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
    rows = [{"method": "SLICOT AB13DD on Delta_o (model-based truth)", "estimate": gamma,
             "error": 0.0, "experiments": 0, "samples": 0, "seconds": 0.0, "status": "ok",
             "converged": True, "convergence": "yes: AB13DD converged (Delta_o stable: "
             f"{'yes' if bool(np.all(s['truth'].stable)) else 'no'})"}]  # fmt: skip

    # FRF grid: periodic orthogonal multisine through Procedure 4, H1 over periods
    t = time.perf_counter()
    with stage("FRF grid (multisine through Procedure 4, H1)"):
        exp = _experiment(s, noise_std, seed + 1)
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
            exp = _experiment(s, noise_std, seed + 3)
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
    status = str(np.asarray(est.status)[k])
    certified = bool(np.asarray(est.certified)[k])
    if not lmi:
        return {
            "status": status,
            "converged": None,
            "convergence": f"n/a: level-set bound, no LMI certificate (--no-lmi); {status}",
        }
    text = (f"{'yes' if certified else 'no'}: the peak model's KYP bound is "
            f"{'certified' if certified else 'not certified'} ({status}); "
            f"{int(est.n_certified)} certificates")  # fmt: skip
    return {"status": status, "converged": certified, "convergence": text}


def sigma(sys, f_hz):
    """Singular values of ``sys`` at ``f_hz`` (rows: frequencies)."""
    G = np.asarray(freqresp(sys, 2 * np.pi * np.asarray(f_hz) * sys.dt))
    return np.linalg.svd(G, compute_uv=False)


def worst_case(model_set, C, gamma, deltas):
    """``max_k J(P(Delta_k), C)`` over sampled Delta (inf if one destabilizes)."""
    W, V = model_set.W, model_set.V
    values = [_robust().criterion(model_set.plant(d), C, W, V).value for d in deltas]
    return float(np.max(values)), int(np.sum(~np.isfinite(values)))


def table_one(r, n_samples, log=print, rp_options=None):
    """Table I: ``J(P^, C)`` and the sampled ``J_WC(P, C)`` for C_exp, C_NP and C_RP."""
    s = r["setup"]
    ms, gamma = s["model_set"], r["gamma"]
    deltas = _robust().random_delta(gamma, 2, 2, s["P_o"].dt, n_samples, seed=1)
    rows = []
    with stage("Table I: worst case of C_exp"):
        wc = ms.worst_case(gamma, n_samples=n_samples, seed=1)
    rows.append({"controller": "C_exp", "J_nominal": wc.nominal, "J_wc_sampled": wc.sampled,
                 "J_wc_bound": wc.lft_bound, "J_true": s["J_true"], "destabilized": 0})  # fmt: skip
    controllers = {}
    t = time.perf_counter()
    with stage("Table I: C_NP by H-infinity synthesis"):
        controllers["C_NP"] = _robust().hinf_synthesis(s["P_hat"], s["W"], s["V"]).controller
    log(f"C_NP: H-infinity synthesis for P^ in {time.perf_counter() - t:.1f} s")
    t = time.perf_counter()
    rp = {"n_iter": 3, **(rp_options or {})}
    with stage("Table I: C_RP by D-K iterations"):
        controllers["C_RP"] = _robust().robust_synthesis(ms, gamma, **rp).controller
    log(f"C_RP: robust synthesis in {time.perf_counter() - t:.1f} s")
    for name, C in controllers.items():
        with stage(f"Table I: J and J_WC of {name}"):
            nominal = _robust().criterion(s["P_hat"], C, s["W"], s["V"]).value
            true = _robust().criterion(s["P_o"], C, s["W"], s["V"]).value
            sampled, unstable = worst_case(ms, C, gamma, deltas)
            # the upper side: the D-scaled skewed-mu bound on a grid (inf: not robustly stable)
            grid = rp.get("n_grid", 200)
            bound = _robust().worst_case_performance(ms, C, gamma, n_samples=1, n_grid=grid)
        rows.append({"controller": name, "J_nominal": float(nominal), "J_wc_sampled": sampled,
                     "J_wc_bound": float(bound.mu_bound), "J_true": float(true),
                     "destabilized": unstable})  # fmt: skip
    return rows


def figures(r, out):
    """Figs. 4/9, 10, 11, 12 and 13 as PNG files in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = r["setup"]
    f = np.logspace(-1, np.log10(499), 1500)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, (i, name) in zip(axes, [(0, "z"), (1, "phi")], strict=True):
        for sys, label, style in ((s["P_o"], "P_o (AVIS model)", "-"), (s["P_hat"], "P^", "--")):
            G = np.asarray(freqresp(sys, 2 * np.pi * f * sys.dt))[:, i, i]
            ax.loglog(f, np.abs(G), style, label=label)
        ax.set(title=f"{name} -> {name}", xlabel="frequency [Hz]", ylabel="|P|")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig04_plant.png", dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogx(f, sigma(s["delta"], f)[:, 0], "k-", label="sigma_max(Delta_o) (model)")
    f_grid = r["bins"] / (r["n_ms"] * s["P_o"].dt)
    ax.semilogx(f_grid, r["grid"], "r.", ms=3, label="FRF grid (H1, Procedure 4)")
    est = r["local"]
    ax.axhline(r["gamma"], color="k", ls=":", label=f"||Delta_o|| = {r['gamma']:.4g} (SLICOT)")
    ax.plot(est.frequency_hz, est.gamma, "gs", label=f"local models + KYP: {est.gamma:.4g}")
    ax.set(xlabel="frequency [Hz]", ylabel="sigma_max", title="Fig. 10: Delta_o")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig10_delta.png", dpi=120)
    plt.close(fig)

    # Figs. 11-12: iterates of Procedure 2 (the same noise sequence: same seeds); the last
    # one is the study's own run
    from scipy.signal import periodogram

    N, dt, seed = r["N"], s["P_o"].dt, r["options"]["seed"]
    u0 = jax.random.normal(jax.random.key(seed), (2, N))
    n_last = r["runs"]["paper"].history.shape[-1]
    iters = sorted({1, min(3, n_last), n_last})
    fig11, ax11 = plt.subplots(len(iters), 2, figsize=(12, 2.7 * len(iters)), squeeze=False,
                               sharex=True)  # fmt: skip
    fig12, ax12 = plt.subplots(len(iters), 1, figsize=(9, 2.7 * len(iters)), squeeze=False,
                               sharex=True)  # fmt: skip
    t = np.arange(N) * dt
    f_peak = float(s["truth"].frequency_hz)
    colors = ("C0", "C1")
    for row, n in enumerate(iters):
        if n == n_last:
            res = r["runs"]["paper"]
        else:
            exp = _experiment(s, r["noise_std"], seed + 3)
            res = power_iteration(exp, u0, n_iter=n, n_outputs=2, dt=dt, throw=False)
        u, y = np.asarray(res.u), np.asarray(res.y)  # the iterate and its measured Delta_o u
        for col, (x, name, what) in enumerate(((u, "u", "input"), (y, "y", "measured output"))):
            ax = ax11[row, col]
            for i in np.argsort(-np.max(np.abs(x), axis=-1)):  # the larger channel behind
                ch = CHANNELS[i]
                ax.plot(t, x[i], lw=0.5, color=colors[i],
                        label=rf"${name}_{{\Delta,{_TEX[ch]}}}$: {ch} channel")  # fmt: skip
            ax.set(
                ylabel=rf"${name}_{{\Delta}}$ [-]",
                title=f"iteration {n}: {what} "
                + (r"$u_\Delta$" if name == "u" else r"$y_\Delta = \Delta_o u_\Delta$ + noise"),
            )
        # one-sided periodogram, density scaling: [signal^2 / Hz]; its integral over
        # 0 .. fs/2 is the mean power of the record
        F, P = periodogram(u, fs=1 / dt, window="boxcar", detrend=False, scaling="density",
                           axis=-1)  # fmt: skip
        ax = ax12[row, 0]
        for i, ch in enumerate(CHANNELS):
            ax.semilogy(F[1:], P[i, 1:], lw=0.6, color=colors[i],
                        label=rf"$u_{{\Delta,{_TEX[ch]}}}$: {ch} channel")  # fmt: skip
        ax.axvline(f_peak, color="k", ls=":", lw=0.8,
                   label=rf"peak of $\bar\sigma(\Delta_o)$: {f_peak:.1f} Hz (SLICOT)")  # fmt: skip
        ax.set(
            xscale="log",
            ylabel=r"PSD of $u_\Delta$ [1/Hz]",
            title=f"iteration {n}: dominant frequency {float(res.frequency_hz):.1f} Hz",
        )
    for ax in ax11[-1]:
        ax.set_xlabel("time [s]")
    ax12[-1, 0].set_xlabel("frequency [Hz]")
    # one legend per figure, above the panels (the channels are the same in every panel), in
    # channel order (z, phi)
    for fig_, axes, top in ((fig11, ax11[0], 0.93), (fig12, ax12[0], 0.92)):
        handles = {lab: h for ax in axes for h, lab in zip(*ax.get_legend_handles_labels())}
        labels = sorted(handles, key=lambda lab: (lab.startswith("peak"), lab.startswith("$y"),
                                                      "phi" in lab))  # fmt: skip
        fig_.legend([handles[lab] for lab in labels], labels, loc="upper center",
                    bbox_to_anchor=(0.5, top + 0.005), ncol=len(labels), fontsize=9,
                    frameon=False)  # fmt: skip
        fig_.tight_layout(rect=(0, 0, 1, top - 0.02))
    fig11.suptitle(r"Fig. 11: Procedure 2 through Procedure 4, input $u_\Delta$ and measured "
                   r"output $y_\Delta$ of $\Delta_o$ (normalized coordinates of (27): no unit)",
                   fontsize=10)  # fmt: skip
    fig12.suptitle(r"Fig. 12: PSD of $u_\Delta$ per channel (one-sided periodogram, density "
                   r"scaling: signal$^2$/Hz; $u_\Delta$ has no unit, so 1/Hz)", fontsize=10)  # fmt: skip
    fig11.savefig(out / "fig11_signals.png", dpi=110)
    fig12.savefig(out / "fig12_psd.png", dpi=110)
    plt.close(fig11)
    plt.close(fig12)

    # Fig. 13: the estimate per iteration, the finite-time norm it converges to and the
    # H-infinity norm; below, the distance to the finite-time norm
    ftn, gamma = r["finite_time_norm"]["value"], r["gamma"]
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True,
                                  gridspec_kw={"height_ratios": (3, 2)})  # fmt: skip
    for method, style in (("paper", "o-"), ("lanczos", "s-")):
        h = np.asarray(r["runs"][method].history)
        n = np.arange(1, h.size + 1)
        ax.plot(n, h, style, ms=3, label=f"Procedure 2 ({method}): {float(h[-1]):.5g}")
        ax2.semilogy(n, np.abs(h / ftn - 1), style, ms=3, label=f"Procedure 2 ({method})")
    ax.axhline(gamma, color="k", ls=":", label=rf"$\|\Delta_o\|_\infty$ = {gamma:.5g} (SLICOT)")
    ax.axhline(ftn, color="C3", ls="--", lw=1,
               label=rf"$\|\Delta_{{o,N}}\|_{{i2}}$ = {ftn:.5g} at N = {r['N']} "
               f"({r['finite_time_norm']['below_hinf_percent']:.2g} % below)")  # fmt: skip
    ax.set(ylabel=r"estimate $\hat\gamma_2^{(n)}$ (22) [-]",
           title=r"Fig. 13: estimated norm $\hat\gamma_2^{(n)}$")  # fmt: skip
    ax.legend(loc="lower right", fontsize=8)
    ax2.axhline(1 - ftn / gamma, color="k", ls=":",
                label=r"$1 - \|\Delta_{o,N}\|_{i2} / \|\Delta_o\|_\infty$")  # fmt: skip
    ax2.set(xlabel="iteration n",
            ylabel=r"$|\hat\gamma_2^{(n)} / \|\Delta_{o,N}\|_{i2} - 1|$")  # fmt: skip
    ax2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig13_estimate.png", dpi=120)
    plt.close(fig)


def _table(rows, columns, fmt):
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(fmt(r)) + " |" for r in rows]
    return lines


def report_markdown(r, t1, n_samples) -> str:
    """The markdown report: the estimate table, the bound (28) and Table I beside the paper's."""
    s = r["setup"]
    ftn = r["finite_time_norm"]

    def est(row):
        f = row.get("frequency_hz")
        e = row.get("error_finite_time")
        return [row["method"], f"{row['estimate']:.6g}", f"{row['error']:+.2%}",
                "" if e is None else f"{e:+.3%}", "" if f is None else f"{f:.2f}",
                str(row["experiments"]), str(row["samples"]), f"{row['seconds']:.1f}",
                row["convergence"]]  # fmt: skip

    def tab(row):
        pj, pw = PAPER_TABLE_I[row["controller"]]
        return [row["controller"], f"{row['J_nominal']:.4g}", f"{row['J_wc_sampled']:.4g}",
                f"{row['J_wc_bound']:.4g}", f"{row['J_true']:.4g}",
                f"{row['destabilized']} / {n_samples}", str(pj), str(pw)]  # fmt: skip

    o = r["options"]
    sizes = (f"N = {o['N']}, {o['n_iter']} iterations, multisine period {o['n_ms']} x "
             f"{o['periods']}")  # fmt: skip
    head = ([f"**{QUICK_LINE}** ({sizes}; the paper: N = 4096, 40 iterations).", ""]
            if r.get("quick") else [f"Full run ({sizes}).", ""])  # fmt: skip
    lines = [
        "# AVIS uncertainty modelling (Oomen et al. 2014) on the jaxhinf AVIS model", "",
        *head,
        f"- true plant: `jaxhinf.plants.avis(output='zphi')`, {s['P_o'].n_states} states; "
        f"nominal model: {s['fit']} (status: {s['fit_status']}); Delta_o: "
        f"{s['delta'].n_states} states, {WEIGHTED} (a campaign's Procedure 4 estimates the "
        "unweighted one, W = V = I)",
        f"- ||Delta_o||_inf = {r['gamma']:.6g} at {float(s['truth'].frequency_hz):.2f} Hz "
        "(SLICOT AB13DD); the paper's set-up: FRF peak 1.95 at 296 Hz, power iterations 1.997",
        f"- finite-time norm ||Delta_o,N||_i2 = {ftn['value']:.6g} at N = {ftn['N']} (the "
        f"experiment's record length): {ftn['below_hinf_percent']:.3g} % below the H-infinity "
        f"norm. This is the value the power iterations converge to ({ftn['method']}, "
        f"{ftn['seconds']:.1f} s).",
        f"- J(P_o, C_exp) = {s['J_true']:.4g} <= J(P^, C_exp) + gamma = "
        f"{s['J_nominal'] + r['gamma']:.4g} (bound (28))",
        f"- closed-loop sensor noise: std {np.array2string(np.asarray(r['noise_std']), precision=3)}"
        f" per output (SNR {r['snr']:g} on the closed-loop output)", "",
        "## Estimates of ||Delta_o||_inf from closed-loop experiments (Procedure 4)", "",
        "error: against ||Delta_o||_inf; vs ||Delta_o,N||: against the finite-time norm at the "
        "power iterations' N; converged: the estimator's own verdict (power iterations: the "
        "status name; a run of a fixed number of iterations stops with max_iter, which is no "
        "convergence test; the last change is the relative change of the estimate in the last "
        "iteration).", "",
        *_table(r["rows"], ["method", "estimate", "error", "vs ||Delta_o,N||", "frequency [Hz]",
                            "experiments", "samples", "time [s]", "converged"], est),
        "", f"## Table I (J_WC sampled on {n_samples} Delta on ||Delta|| = gamma, a lower bound;"
        " the bound column: (28)/LFT for C_exp, the grid skewed-mu bound for C_NP and C_RP, inf when the set is not robustly stable)",
        "",
        *_table(t1, ["controller", "J(P^, C)", "J_WC sampled", "J_WC bound", "J(P_o, C)",
                     "destabilized", "paper J(P^, C)", "paper J_WC"], tab),
        "", "## Figures", "",
        "- fig04_plant.png: |P| of the z and phi responses, P_o and P^;",
        "- fig10_delta.png: sigma_max(Delta_o), the FRF grid and the local-model peak;",
        "- fig11_signals.png (Fig. 11): u_Delta and the measured y_Delta of Procedure 2 at "
        "iterations 1, 3 and the last, per channel (z, phi), named in the legend above the "
        "panels; time in s; the signals are those of Delta_o (29), in the normalized "
        "coordinates of the dual-Youla set (27): they have no physical unit ([-]); u_Delta has "
        "the energy of the white initial input (23);",
        "- fig12_psd.png (Fig. 12): the PSD of u_Delta per channel (z, phi, named in the "
        "legend): the one-sided periodogram (`scipy.signal.periodogram`, boxcar window, no "
        "detrending, scaling='density'), |U(f)|^2 dt / N doubled for 0 < f < fs/2, in "
        f"signal^2/Hz (here 1/Hz); it integrates over 0 .. {0.5 / s['P_o'].dt:g} Hz to the mean "
        "power of the record; frequency in Hz (the DC bin left out on the log axis), the dotted "
        "line at the SLICOT peak frequency;",
        "- fig13_estimate.png (Fig. 13): the estimate (22) per iteration (paper and Lanczos) "
        "with ||Delta_o||_inf and the finite-time norm ||Delta_o,N||_i2 they converge to; "
        "below, the relative distance to the finite-time norm.",
    ]  # fmt: skip
    return "\n".join(lines) + "\n"


def write_report(r, out, n_samples=100, log=print, rp_options=None) -> dict:
    """Table I, the figures, ``avis.md`` and ``avis.json`` in ``out``; returns the JSON dict.

    ``n_samples`` boundary ``Delta`` estimate each ``J_WC`` of Table I; ``rp_options`` go to
    :func:`jaxhinf.robust.robust_synthesis` for ``C_RP`` (default 3 D-K iterations).
    """
    import json
    from pathlib import Path

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t1 = table_one(r, n_samples, log=log, rp_options=rp_options)
    with stage("figures"):
        figures(r, out)
    text = report_markdown(r, t1, n_samples)
    (out / "avis.md").write_text(text)
    s = r["setup"]
    doc = {"quick": bool(r.get("quick", False)), "gamma": r["gamma"],
           "finite_time_norm": r["finite_time_norm"],
           "J_true": s["J_true"], "J_nominal": s["J_nominal"],
           "bound_28": s["J_nominal"] + r["gamma"], "nominal_model": s["fit"],
           "options": r["options"], "rows": r["rows"], "table_I": t1,
           "delta": WEIGHTED}  # fmt: skip
    (out / "avis.json").write_text(json.dumps(doc, indent=1, default=float))
    return {"markdown": text, **doc}
