"""Monte Carlo studies: many noise realizations of any jaxhinf computation, at scale.

:func:`run` vmaps a study ``key -> pytree`` over blocks of keys, shards the blocks over every
device (and every host after ``jax.distributed.initialize``), checkpoints completed chunks and
resumes after a crash. The results do not depend, bit for bit, on how the work was cut.
"""

from ._bootstrap import ConfidenceInterval as ConfidenceInterval
from ._bootstrap import bootstrap_ci as bootstrap_ci
from ._config import load_config as load_config
from ._config import run_config as run_config
from ._plots import plot_convergence as plot_convergence
from ._plots import plot_histogram as plot_histogram
from ._result import MonteCarloResult as MonteCarloResult
from ._result import summarize as summarize
from ._run import run as run
from ._studies import lrm_peak_study as lrm_peak_study
from ._studies import power_iteration_study as power_iteration_study
from ._summaries import CountSummary as CountSummary
from ._summaries import FieldSummary as FieldSummary
from ._summaries import Summary as Summary

__all__ = [
    "ConfidenceInterval",
    "CountSummary",
    "FieldSummary",
    "MonteCarloResult",
    "Summary",
    "bootstrap_ci",
    "load_config",
    "lrm_peak_study",
    "plot_convergence",
    "plot_histogram",
    "power_iteration_study",
    "run",
    "run_config",
    "summarize",
]
