"""
A reference Monte Carlo study through the harness
=================================================

Bias and variance of the power-iteration estimate ([O14] Procedure 2 with estimator
[O14 (22)], and Lanczos) and of the local-model peak over many output-noise realizations,
through :func:`jaxhinf.montecarlo.run`: keys folded per realization, vmapped blocks,
checkpoints, summaries with bootstrap intervals (:func:`jaxhinf.montecarlo.summarize`) and the
harness's plots (:func:`jaxhinf.montecarlo.plot_histogram`,
:func:`jaxhinf.montecarlo.plot_convergence`); the first-order standard deviation
``sqrt(lambda_e / (2 q N))`` is checked against the Monte Carlo one.

The output and the figures below are those of the slow test group's run of
``python examples/montecarlo_noise.py --quick`` (smaller sizes than the paper's, the same code paths; the
date, machine and commit of the run are printed under the output). The site's build does not
run it: it takes about 3 minutes on two cores. Without ``--quick`` it runs the published sizes and
writes to ``examples/output/``.
"""

# sphinx_gallery_thumbnail_number = 1
# sphinx_gallery_start_ignore
from _gallery_pages import slow_run

OUT = slow_run("montecarlo_noise")  # the slow run's figures, shown below
# sphinx_gallery_end_ignore
# python examples/montecarlo_noise.py --quick --out OUT

# %%
# The script
# ----------
#
# ``examples/montecarlo_noise.py``, as it is in the repository (the download below is this file):
#
# .. literalinclude:: ../../examples/montecarlo_noise.py
#    :language: python
