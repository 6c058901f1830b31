"""``jaxhinf campaign status`` and ``report``: where a campaign's estimate stands, whether it
converged and what could make it wrong, as text, markdown, JSON and a figure.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from .._errors import InputError
from ._campaign_systems import UNWEIGHTED, reference


def status(args) -> int:
    """``campaign status``: where the estimate stands (and its convergence plot)."""
    from .._campaign import Campaign

    c = Campaign(args.dir)
    s = c.summary()
    print(format_status(s, c))
    if s["kind"] == "power":
        path = Path(args.plot) if args.plot else c.directory.file("convergence.png")
        with c.directory.locked():  # it writes into the directory: one writer at a time
            _plot_convergence(s, path)
        print(f"  wrote      {path}")
    return 0


def format_status(s: dict, c) -> str:
    head = f"campaign {s['campaign']} in {c.directory.path}"
    if s["kind"] == "multisine":
        return "\n".join([
            head + f" (multisine, {s['design']}, lines {s['bins'][0]}..{s['bins'][1]}, "
            f"{s['periods']} periods of N = {s['N']})",
            f"  used       {s['n_experiments']} of {s['experiments_needed']} experiment(s), "
            f"{s['n_samples']} samples",
            "  status     " + ("all measured: jaxhinf campaign report" if s["done"]
                               else f"waits for experiment {s['n_experiments'] + 1}"),
        ])  # fmt: skip
    hist = ", ".join(f"{h:.6g}" for h in s["history"][-8:]) or "(no iteration yet)"
    if len(s["history"]) > 8:
        hist = "..., " + hist
    direction = lambda v: "[" + ", ".join(f"{x:.3f}" for x in v) + "]"  # noqa: E731
    settled = "" if s["frequency_stable"] else " (not settled: the peak of the current input)"
    lines = [
        head + f" (Procedure {s['procedure']}, {s['method']}, {s['n_outputs']}x{s['n_inputs']}, "
        f"N = {s['N']}, dt = {s['dt']:g} s)",
        f"  estimate   {s['gamma']:.6g} ("
        + (f"{s['dB']:.2f} dB" if s["dB"] is not None else "no estimate yet")
        + f") after {s['n_iterations']} of "
        f"{s['max_iterations']} iteration(s)",
        f"  converged  {verdict(s)}",
        f"  history    {hist}",
        f"  dominant   {s['frequency_hz']:.6g} Hz{settled}; input direction "
        f"{direction(s['input_direction'])}, output direction {direction(s['output_direction'])}",
        f"  used       {s['n_experiments']} experiment(s), {s['n_samples']} samples",
        "  status     " + (f"finished ({s['status']}: {s['stopped_by']})" if s["done"]
                           else f"waits for experiment {s['n_experiments'] + 1}"),
    ]  # fmt: skip
    if s["procedure"] == 4:
        lines.insert(1, f"  estimates  {UNWEIGHTED}")
    if "reference" in s:
        lines.insert(2 if s["procedure"] == 4 else 1, "  reference  " + _reference_text(s))
    lines += [f"  warning    {w}" for w in s["warnings"]]
    return "\n".join(lines)


def _reference_text(s: dict) -> str:
    ref = s["reference"]
    norm = "||Delta_o||_inf" if s["procedure"] == 4 else "||P||_inf"
    ratio = ref["estimate_over_hinf_norm"]
    return (f"{norm} = {ref['hinf_norm']:.6g} at {ref['frequency_hz']:.4g} Hz ({ref['method']} "
            f"on --reference-plant {ref['plant']}), finite-time norm {ref['finite_time_norm']:.6g} "
            f"at N = {ref['N']}" + (f"; the estimate is {ratio:.4g} of it" if ratio else ""))


def verdict(s: dict) -> str:
    """``yes``/``no`` and the estimated distance from the limit, the same words everywhere."""
    if not s["n_iterations"]:
        return "no (no iteration yet)"
    err = s["error_estimate"]
    how = f"estimated {err:.2%} from its limit" if err is not None else "no error estimate yet"
    return ("yes" if s["converged"] else "no") + f" ({how})"


def _plot_convergence(s: dict, path: Path) -> None:
    """The estimate over the iterations (and, for Procedure 1, the published (17))."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from .._atomic import atomic_write

    fig = Figure(figsize=(6, 3.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    h = s["history"]
    it = np.arange(1, len(h) + 1)
    ax.plot(it, h, "o-", ms=3, label="reported estimate")
    if "paper_history" in s:
        ax.plot(it, s["paper_history"], "x--", ms=3, lw=0.8, color="0.5",
                label="Rayleigh quotient (17), as published")  # fmt: skip
        ax.axhline(0.0, color="0.8", lw=0.5)
    ax.set_xlabel("iteration")
    ax.set_ylabel("estimate of ||Delta||")
    verdict = "converged" if s["converged"] else "not converged"
    ax.set_title(f"campaign {s['campaign']}: {s['gamma']:.5g} after {s['n_experiments']} "
                 f"experiments ({verdict})", fontsize=9)  # fmt: skip
    ax.grid(True, alpha=0.3)
    if len(h):
        ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))


def _power_report(c, s: dict, figure: str) -> str:
    """``report.md`` of a power campaign: the estimate and its verdict, warnings, the history
    table, the convergence figure and the campaign's settings."""
    spec = c.spec
    err = s["error_estimate"]
    lines = [
        f"Procedure {spec.procedure} ({spec.method}) on a {spec.n_outputs}x{spec.n_inputs} "
        f"system, N = {spec.N} samples per experiment, dt = {spec.dt:g} s. It estimates "
        + (f"{UNWEIGHTED} (not the weighted Delta_o of `jaxhinf avis`)." if spec.procedure == 4
           else "the norm of the rig's system from the excitation to the record."),
        "",
        "| | |",
        "|---|---|",
        f"| estimate of the finite-time norm | {s['gamma']:.6g}"
        + (f" ({s['dB']:.2f} dB)" if s["dB"] is not None else "") + " |",
        f"| converged | {'yes' if s['converged'] else '**no**'}"
        + (f" (estimated {err:.2%} from its limit)" if err is not None else "") + " |",
        f"| iterations | {s['n_iterations']} of {s['max_iterations']} |",
        f"| status | {s['status']}"
        + (f": {s['stopped_by']}" if s["stopped_by"] else "") + " |",
        f"| dominant frequency | {s['frequency_hz']:.6g} Hz"
        + ("" if s["frequency_stable"] else " (not settled)") + " |",
        f"| record length | estimated {s['shortfall']:.2%} below the H-infinity norm at N = "
        f"{spec.N} |",
        f"| experiments | {s['n_experiments']} ({s['n_samples']} samples) |",
    ]  # fmt: skip
    if "reference" in s:
        lines.append(f"| reference | {_reference_text(s)} |")
    lines.append("")
    lines += ["## Warnings", ""]
    lines += [f"- {w}" for w in s["warnings"]] or ["None."]
    lines += ["", "## History", ""]
    paper = s.get("paper_history")
    freq = s["frequency_history_hz"]
    if paper is not None:
        lines += ["| iteration | estimate | (17) as published | dominant Hz |", "|---|---|---|---|"]
        lines += [f"| {k + 1} | {h:.6g} | {p:.6g} | {f:.4g} |"
                  for k, (h, p, f) in enumerate(zip(s["history"], paper, freq))]  # fmt: skip
    else:
        lines += ["| iteration | estimate | dominant Hz |", "|---|---|---|"]
        lines += [f"| {k + 1} | {h:.6g} | {f:.4g} |"
                  for k, (h, f) in enumerate(zip(s["history"], freq))]  # fmt: skip
    lines += ["", f"![convergence]({figure})", "", "## Settings", ""]
    lines += [f"- `{k}`: {v}" for k, v in s["settings"].items()]
    return "\n".join(lines) + "\n"


def report(args) -> int:
    from .._campaign import Campaign

    c = Campaign(args.dir)
    out = Path(args.out) if args.out else c.directory.path
    if not out.is_dir():
        raise InputError(f"--out {out}: no such directory")
    if args.reference_plant and c.spec.kind != "power":
        raise InputError("--reference-plant is for power campaigns (--procedure)")
    ref = reference(c, args.reference_plant) if args.reference_plant else None
    from .._atomic import atomic_write

    with c.directory.locked():  # it writes into the directory: one writer at a time
        if c.spec.kind == "multisine":
            report, text = _multisine_report(c, args)
            md = f"# Campaign {c.spec.id}\n\n{text}\n"
            if report.get("warnings"):
                md += "\n" + "\n".join(f"- warning: {w}" for w in report["warnings"]) + "\n"
        else:
            report = c.summary()
            report["estimated"] = (UNWEIGHTED if c.spec.procedure == 4
                                   else "the rig's system, excitation to record")  # fmt: skip
            if ref is not None:
                g = report["gamma"]
                report["reference"] = ref | {
                    "estimate_over_hinf_norm": g / ref["hinf_norm"] if ref["hinf_norm"] else None,
                    "estimate_over_finite_time_norm": (g / ref["finite_time_norm"]
                                                       if ref["finite_time_norm"] else None)}  # fmt: skip
            multisine_only = ("id", "format", "bins", "periods", "design", "rms")
            report["settings"] = {k: v for k, v in json.loads(c.spec.to_json()).items()
                                  if k not in multisine_only}  # fmt: skip
            text = format_status(report, c)
            figure = "convergence.png"
            _plot_convergence(report, out / figure)
            md = f"# Campaign {c.spec.id}\n\n" + _power_report(c, report, figure)
        atomic_write(out / "report.md", lambda f: f.write(md.encode()))
        atomic_write(out / "report.json",
                     lambda f: f.write((json.dumps(report, indent=2) + "\n").encode()))  # fmt: skip
    for w in report.get("warnings", ()):
        print(f"jaxhinf campaign: warning: {w}", file=sys.stderr)
    print(text.strip("`\n"))
    print(f"  wrote      {out / 'report.md'}, {out / 'report.json'}"
          + ("" if c.spec.kind == "multisine" else f", {out / 'convergence.png'}"))  # fmt: skip
    return 0


def _multisine_report(c, args):
    """LRM and the inter-grid peak of ``jaxhinf estimate`` on the accepted records (also
    written to ``DIR/records.npz``: ``jaxhinf estimate --data DIR/records.npz`` agrees)."""
    from .. import hinf_from_records
    from .._atomic import atomic_write
    from .._campaign._campaign import multisine_design
    from ._estimate import as_options, format_report

    s = c.spec
    if not c.done:
        raise InputError(f"{c.directory.path}: {s.n_multisine_experiments - c.sequence + 1} "
                         "multisine experiment(s) not measured yet; run next/tell first")  # fmt: skip
    data = c.directory.file("records.npz")
    u = np.asarray(multisine_design(s).u)
    y = c.accepted_records()
    atomic_write(data, lambda f: np.savez(f, u=u, y=y, dt=np.array(s.dt)))
    try:
        est = hinf_from_records(u, y, dt=s.dt, periods=s.periods, window=args.window,
                                orders=args.orders, peak=args.peak)  # fmt: skip
    except InputError as err:
        raise as_options(err) from err
    report = {"file": str(data), **est.as_dict(), "campaign": s.id}
    return report, "```\n" + format_report(report) + "\n```"
