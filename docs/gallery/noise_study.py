"""
Bias and variance under output noise ([O14] Sec. III-C3)
========================================================

The claims of [O14] Sec. III-C3 tested by Monte Carlo: the estimate from the exact eigenvector
is unbiased with a variance proportional to the noise variance and decreasing with the
experiment length N; and the bias of the iterated estimate, against N and the signal-to-noise
ratio, for ``method="paper"`` ([O14 (17)], [O14 (22)]) and ``method="lanczos"``. All
realizations of a setting run in one batched :func:`jaxhinf.power_iteration` call.

What follows ran while this site was built: ``python examples/noise_study.py --quick`` (smaller sizes
than the paper's, the same code paths), its printed tables and its figures.
"""

# sphinx_gallery_thumbnail_number = 1
# sphinx_gallery_start_ignore
from _gallery_pages import load, out_dir

example = load("noise_study")  # examples/noise_study.py as a module
OUT = out_dir()  # its figures, shown below
# sphinx_gallery_end_ignore
status = example.main(["--quick", "--out", str(OUT)])  # 0: done; the claims are printed with the tables

# %%
# The script
# ----------
#
# ``examples/noise_study.py``, as it is in the repository (the download below is this file):
#
# .. literalinclude:: ../../examples/noise_study.py
#    :language: python
