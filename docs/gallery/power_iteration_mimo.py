"""
Procedure 2 on a 2x2 motion system ([O14] Figs. 11-13)
======================================================

The H-infinity norm of the lightly damped two-mass system :func:`jaxhinf.plants.two_mass` is
estimated from noisy experiments only, starting from white noise: [O14] Procedure 2 with
estimator [O14 (22)] as published (``method="paper"``) and its Krylov acceleration
(``method="lanczos"``, :doc:`/concepts/lanczos`). Every experiment of the paper run is recorded
with the ask/tell driver :class:`jaxhinf.PowerIteration`; the figures show the measured inputs
and outputs of iterations 1, 3 and 40 (Fig. 11), their power spectral densities (Fig. 12) and
the estimate per iteration against SLICOT's value (Fig. 13).

What follows ran while this site was built: ``python examples/power_iteration_mimo.py --quick`` (smaller sizes
than the paper's, the same code paths), its printed tables and its figures.
"""

# sphinx_gallery_thumbnail_number = 1
# sphinx_gallery_start_ignore
from _gallery_pages import load, out_dir

example = load("power_iteration_mimo")  # examples/power_iteration_mimo.py as a module
OUT = out_dir()  # its figures, shown below
# sphinx_gallery_end_ignore
status = example.main(["--quick", "--out", str(OUT)])  # 0: done

# %%
# The script
# ----------
#
# ``examples/power_iteration_mimo.py``, as it is in the repository (the download below is this file):
#
# .. literalinclude:: ../../examples/power_iteration_mimo.py
#    :language: python
