"""jaxhinf: data-driven H-infinity norm estimation and data-driven control with JAX kernels.

Importing jaxhinf enables 64-bit floats in JAX (``jax_enable_x64``): the H-infinity norm of
lightly damped systems needs them. Set ``JAXHINF_X64=0`` before the import to keep JAX's default.
It also adds ``--xla_cpu_enable_concurrency_optimized_scheduler=false`` to ``XLA_FLAGS`` (a
deadlock guard, see below); ``JAXHINF_XLA_FLAGS=0`` leaves ``XLA_FLAGS`` alone.
"""

# ruff: noqa: E402  (XLA_FLAGS and x64 must be set before the imports below)
import os as _os
from importlib.metadata import PackageNotFoundError as _NotFound
from importlib.metadata import version as _version

# XLA:CPU's concurrency-optimized scheduler runs independent LAPACK calls (QR, triangular
# solves, inverses) side by side with matrix products; on a 2-core machine that deadlocked
# about half of the runs of our batched least-squares kernels (jax 0.10.2). Turn it off unless
# the user chose otherwise; it must be set before JAX starts its CPU backend.
_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"
if (
    _FLAG not in _os.environ.get("XLA_FLAGS", "")
    and _os.environ.get("JAXHINF_XLA_FLAGS", "1") != "0"
):
    _os.environ["XLA_FLAGS"] = (_os.environ.get("XLA_FLAGS", "") + f" {_FLAG}=false").strip()

import jax as _jax

if _os.environ.get("JAXHINF_X64", "1") != "0":
    _jax.config.update("jax_enable_x64", True)

from . import kernels as kernels
from . import plants as plants
from ._campaign import Campaign as Campaign
from ._campaign import CampaignRig as CampaignRig
from ._campaign import CampaignSpec as CampaignSpec
from ._campaign import load_system as load_system
from ._campaign import save_system as save_system
from ._errors import IllPosedError as IllPosedError
from ._errors import InputError as InputError
from ._errors import InputTypeError as InputTypeError
from ._errors import JaxhinfError as JaxhinfError
from ._errors import NonFiniteError as NonFiniteError
from ._errors import NumericalError as NumericalError
from ._errors import OrderError as OrderError
from ._errors import SampleTimeError as SampleTimeError
from ._errors import ShapeError as ShapeError
from ._errors import SolverError as SolverError
from ._errors import UnstableSystemError as UnstableSystemError
from ._experiment import Experiment as Experiment
from ._hinf import HinfResult as HinfResult
from ._hinf import finite_time_norm as finite_time_norm
from ._hinf import hinf_norm as hinf_norm
from ._host import aligned_empty as aligned_empty
from ._local import Descriptor as Descriptor
from ._local import FrfEstimate as FrfEstimate
from ._local import IOData as IOData
from ._local import LinfResult as LinfResult
from ._local import LocalHinfResult as LocalHinfResult
from ._local import LocalModels as LocalModels
from ._local import LocalPeakResult as LocalPeakResult
from ._local import ModelSensitivity as ModelSensitivity
from ._local import PeriodicityResult as PeriodicityResult
from ._local import RecordsEstimate as RecordsEstimate
from ._local import band_edge_warning as band_edge_warning
from ._local import detect_lines as detect_lines
from ._local import detect_periods as detect_periods
from ._local import etfe as etfe
from ._local import finite_frequency_linf as finite_frequency_linf
from ._local import h1 as h1
from ._local import hinf_from_local_models as hinf_from_local_models
from ._local import hinf_from_records as hinf_from_records
from ._local import local_peak as local_peak
from ._local import lpm as lpm
from ._local import lrm as lrm
from ._local import model_sensitivity as model_sensitivity
from ._local import periodicity_test as periodicity_test
from ._local import read_io_data as read_io_data
from ._power import STATUS_MESSAGES as STATUS_MESSAGES
from ._power import PowerIteration as PowerIteration
from ._power import PowerIterationResult as PowerIterationResult
from ._power import power_iteration as power_iteration
from ._signals import Multisine as Multisine
from ._signals import dft as dft
from ._signals import excited_bins as excited_bins
from ._signals import multisine as multisine
from ._signals import split_periods as split_periods
from ._simulate import lifted_matrix as lifted_matrix
from ._simulate import markov as markov
from ._simulate import simulate as simulate
from ._simulate import toeplitz_matvec as toeplitz_matvec
from ._simulate import toeplitz_rmatvec as toeplitz_rmatvec
from ._status import Status as Status
from ._system import StateSpace as StateSpace
from ._system import append as append
from ._system import as_statespace as as_statespace
from ._system import c2d as c2d
from ._system import feedback as feedback
from ._system import freqresp as freqresp
from ._system import is_stable as is_stable
from ._system import lft as lft
from ._system import parallel as parallel
from ._system import series as series
from ._system import sigma_max as sigma_max

__all__ = [
    "STATUS_MESSAGES",
    "Campaign",
    "CampaignRig",
    "CampaignSpec",
    "Descriptor",
    "Experiment",
    "FrfEstimate",
    "HinfResult",
    "IOData",
    "IllPosedError",
    "InputError",
    "InputTypeError",
    "JaxhinfError",
    "LinfResult",
    "LocalHinfResult",
    "LocalModels",
    "LocalPeakResult",
    "ModelSensitivity",
    "Multisine",
    "NonFiniteError",
    "NumericalError",
    "OrderError",
    "PeriodicityResult",
    "PowerIteration",
    "PowerIterationResult",
    "RecordsEstimate",
    "SampleTimeError",
    "ShapeError",
    "SolverError",
    "StateSpace",
    "Status",
    "UnstableSystemError",
    "aligned_empty",
    "append",
    "as_statespace",
    "band_edge_warning",
    "c2d",
    "detect_lines",
    "detect_periods",
    "dft",
    "etfe",
    "excited_bins",
    "feedback",
    "finite_frequency_linf",
    "finite_time_norm",
    "freqresp",
    "h1",
    "hinf_from_local_models",
    "hinf_from_records",
    "hinf_norm",
    "is_stable",
    "kernels",
    "lft",
    "lifted_matrix",
    "load_system",
    "local_peak",
    "lpm",
    "lrm",
    "markov",
    "model_sensitivity",
    "montecarlo",
    "multisine",
    "parallel",
    "periodicity_test",
    "plants",
    "power_iteration",
    "read_io_data",
    "robust",
    "save_system",
    "series",
    "sigma_max",
    "simulate",
    "split_periods",
    "toeplitz_matvec",
    "toeplitz_rmatvec",
    "tuning",
]

# Subpackages imported on first use (PEP 562): robust, tuning and montecarlo pull in scipy.signal,
# cvxpy and friends (about a second), which the campaign commands and most scripts never need.
_LAZY = ("montecarlo", "robust", "tuning")


def __getattr__(name):
    if name in _LAZY:
        import importlib

        module = importlib.import_module(f".{name}", __name__)
        globals()[name] = module
        return module
    raise AttributeError(f"module 'jaxhinf' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


try:
    __version__ = _version("jaxhinf")
except _NotFound:  # pragma: no cover - running from a source tree without installation
    __version__ = "0.0.0+unknown"
