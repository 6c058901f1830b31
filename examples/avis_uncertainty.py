"""The AVIS uncertainty-modelling study of Oomen et al. (2014): the table, Table I, Figs. 4, 10-13.

The study is the command ``jaxhinf avis`` (this script runs it, with the same options): the 2x2 (z, phi)
AVIS model as the true plant, ``C^exp``, the weights of Sec. II-C, an order-8 nominal model, the
dual-Youla ``Delta_o`` (29) and its norm by SLICOT, and the data-driven estimates through the
noisy closed loop of Procedure 4 (FRF grid, Procedure 2 and Lanczos, local models + KYP). This
script adds the figures and Table I:

* Fig. 4/9: sigma of the z and phi responses of the plant model (true) and of P^;
* Fig. 10: sigma_max(Delta_o) (true), the FRF-grid estimate and the local-model peak;
* Figs. 11-12: u_Delta and the measured y_Delta = Delta_o u_Delta (+ noise) at iterations 1, 3 and
  the last of Procedure 2, and the power spectral density of u_Delta;
* Fig. 13: the estimate (22) per iteration (paper and Lanczos) against the truth;
* Table I: J(P^, C) and J_WC(P, C) for C^exp, C_NP (H-infinity optimal for P^) and C_RP (the
  robust design of :func:`jaxhinf.robust.robust_synthesis`), J_WC sampled on 100 boundary
  Delta (a lower bound) and bounded above by (28) / the LFT.

Run ``python examples/avis_uncertainty.py [--quick] [--out DIR] [--fit balanced]`` (or
``jaxhinf avis --help`` for every option).
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

from jaxhinf.__main__ import main as jaxhinf_main


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--out" not in argv:
        argv += ["--out", str(Path("examples") / "output" / "avis")]
    return jaxhinf_main(["avis", *argv])


if __name__ == "__main__":
    raise SystemExit(main())
