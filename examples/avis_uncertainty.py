"""The AVIS uncertainty-modelling study of Oomen et al. (2014): the table, [O14] Table I,
[O14] Figs. 4, 10-13.

The study of ``jaxhinf avis``: the 2x2 (z, phi) AVIS model as the true plant, ``C^exp``, the
weights of [O14] Sec. II-C, an order-8 nominal model, the dual-Youla ``Delta_o`` [O14 (29)] and
its norm by SLICOT, and the data-driven estimates through the noisy closed loop of
[O14] Procedure 4 (FRF grid, [O14] Procedure 2 and Lanczos, local models + KYP). This script
adds the figures and [O14] Table I:

* [O14] Fig. 4/9: sigma of the z and phi responses of the plant model (true) and of P^;
* [O14] Fig. 10: sigma_max(Delta_o) (true), the FRF-grid estimate and the local-model peak;
* [O14] Figs. 11-12: u_Delta and the measured y_Delta = Delta_o u_Delta (+ noise) at iterations
  1, 3 and the last of [O14] Procedure 2, and the power spectral density of u_Delta;
* [O14] Fig. 13: the estimate [O14 (22)] per iteration (paper and Lanczos) against the truth;
* [O14] Table I: J(P^, C) and J_WC(P, C) for C^exp, C_NP (H-infinity optimal for P^) and C_RP
  (the robust design of :func:`jaxhinf.robust.robust_synthesis`), J_WC sampled on 100 boundary
  Delta (a lower bound) and bounded above by [O14 (28)] / the LFT.

The study is a library function, :func:`jaxhinf.robust.avis_study`, and its report
:func:`jaxhinf.robust.write_avis_report`; ``jaxhinf avis`` calls the same two.

Run ``python examples/avis_uncertainty.py [--quick] [--out DIR] [--fit balanced]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from jaxhinf import robust


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="The AVIS study of Oomen et al. (2014).")
    parser.add_argument("--quick", action="store_true", help="small sizes, not the paper's")
    parser.add_argument("--out", default=str(Path("examples") / "output" / "avis"))
    parser.add_argument("--fit", choices=("control_relevant", "balanced"),
                        default="control_relevant")  # fmt: skip
    args = parser.parse_args(argv)
    r = robust.avis_study(quick=args.quick, fit=args.fit)
    for row in r["rows"]:
        print(f"{row['method']}: {row['estimate']:.6g} ({row['error']:+.2%}), converged "
              f"{row['convergence']}")  # fmt: skip
    quick_synthesis = dict(n_iter=1, n_grid=80, n_samples=10) if args.quick else None
    doc = robust.write_avis_report(r, args.out, n_samples=20 if args.quick else 100,
                                   rp_options=quick_synthesis)  # fmt: skip
    print(doc["markdown"].split("## Table I", 1)[1])
    print(f"wrote {args.out}/avis.md, avis.json and Figs. 4, 10-13")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
