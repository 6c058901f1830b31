"""Rehearse [O14] Procedure 4 (Oomen et al., 2014) on the AVIS model, through files only.

A measurement campaign as it runs on the real vibration-isolation table: the estimator writes an
excitation file (the reference ``r`` of [O14 (30)] for the loop with ``C^exp``), the rig applies
it and writes a record (the measured plant outputs), the campaign validates the record and
computes the output of ``Delta_o`` by [O14 (31)]. Here the rig is :class:`jaxhinf.CampaignRig` on
the 2x2 (z, phi) AVIS model with measurement noise, so no array passes between the estimator
and the "rig" except through the CSV files in ``--out``. The same campaign from the command line
(``campaign systems`` writes the controller and the order-8 model this script writes, and the
plant)::

    jaxhinf campaign systems SYS --plant avis --order 8
    jaxhinf campaign init DIR --procedure 4 --inputs 2 --outputs 2 --samples 1024 --dt 0.001 \\
        --controller SYS/controller.npz --model SYS/model.npz --iterations 10
    jaxhinf campaign next DIR          # writes DIR/excitations/exc-0001.csv
    jaxhinf campaign simulate DIR --plant avis --noise 1e-5   # the rig: DIR/records/rec-0001.csv
    jaxhinf campaign tell DIR DIR/records/rec-0001.csv
    ...                                 # until tell says finished
    jaxhinf campaign status DIR && jaxhinf campaign report DIR --reference-plant avis

At the end the estimate of ``||Delta_o||_inf`` is printed beside SLICOT's value for the model.
``Delta_o`` here is that of the unweighted dual-Youla set (``jaxhinf.robust.dual_youla(P^, C)``,
normalized coprime factors; the campaign takes no weights), with an order-8 balanced truncation
of the model as ``P^``. Run ``python examples/campaign_avis.py [--quick] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # the figure goes to a file
import matplotlib.pyplot as plt

import jaxhinf as jh
from jaxhinf import plants, robust


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 256, 3 iterations")
    ap.add_argument("--out", default=str(Path("examples") / "output" / "campaign_avis"))
    args = ap.parse_args(argv)
    N, n_iter = (256, 3) if args.quick else (1024, 10)

    P_o = plants.avis(output="zphi")  # the "true" table the rig stands for
    C = plants.avis_controller("zphi")
    P_hat = robust.balanced_truncation(P_o, 8)  # the nominal model of the campaign
    out = Path(args.out)
    shutil.rmtree(out / "campaign", ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    jh.save_system(out / "controller.npz", C)
    jh.save_system(out / "model.npz", P_hat)

    spec = jh.CampaignSpec.power(jh.Campaign.new_id(), 4, 2, 2, N, P_o.dt, n_iter=n_iter)
    campaign = jh.Campaign.create(out / "campaign", spec, controller=str(out / "controller.npz"),
                                  model=str(out / "model.npz"))  # fmt: skip
    rig = jh.CampaignRig(P_o, noise_std=1e-5, seed=1, controller=C)
    history = []  # (experiment, estimate) after each completed iteration (1 + p q experiments)
    while not campaign.done:
        exc = campaign.next_excitation()  # the file the rig reads
        rig.answer(exc.path, exc.record)  # the file the rig writes
        seq = campaign.tell(exc.record)  # validated, then the estimate advances
        s = campaign.summary()
        if s["n_iterations"] > len(history):
            history.append((seq, s["gamma"]))
        print(f"experiment {seq:3d}: estimate {s['gamma']:.5g} after {s['n_iterations']} iteration(s)")

    s = campaign.summary()
    delta = robust.dual_youla(P_hat, C).delta_from_plant(P_o)
    truth = jh.hinf_norm(delta)
    finite = jh.finite_time_norm(delta, N)  # what the estimate converges to at this N
    state = "converged" if s["converged"] else "not converged"
    print(f"\nProcedure 4 through files: ||Delta_o|| estimate {s['gamma']:.5g} at "
          f"{s['frequency_hz']:.3g} Hz from {s['n_experiments']} experiments ({s['n_samples']} "
          f"samples), {state} after {s['n_iterations']} of {s['max_iterations']} iterations")  # fmt: skip
    print(f"finite-time norm at N = {N} (the limit of the iteration, from the model): "
          f"{finite:.5g}")  # fmt: skip
    print(f"SLICOT on the model:       ||Delta_o||_inf = {float(truth.gamma):.5g} at "
          f"{float(truth.frequency_hz):.3g} Hz, the unweighted Delta_o (W = V = I; N = {N} "
          "is a finite-time lower bound)")  # fmt: skip
    print(f"campaign directory: {out / 'campaign'}")
    plot(history, float(truth.gamma), finite, out / "campaign_avis.png")
    return 0


def plot(history, truth, finite, path):
    """The estimate after each iteration, against the model's norms."""
    fig, ax = plt.subplots(figsize=(7, 3.8), constrained_layout=True)
    seq, gamma = zip(*history, strict=True)
    ax.plot(seq, gamma, "o-", label="campaign estimate (after each iteration)")
    ax.axhline(truth, color="k", ls="--", label=f"SLICOT ||Delta_o||_inf = {truth:.4g}")
    ax.axhline(finite, color="C1", ls=":", label=f"finite-time norm at N = {finite:.4g}")
    ax.set_xlabel("experiments told")
    ax.set_ylabel("estimate of ||Delta_o||")
    ax.set_title("Procedure 4 on the AVIS model, through excitation and record files")
    ax.set_ylim(0, 1.1 * truth)
    ax.legend(loc="lower right")
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
