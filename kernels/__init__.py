"""Pure, jitted array kernels of jaxhinf: arrays in, arrays out, batch dimensions first.

Nothing here imports the rest of ``jaxhinf``; the user-facing wrappers (argument checks, systems,
results) live in ``jaxhinf`` itself.

Pass JAX arrays. A numpy argument whose data are 64-byte aligned is used in place on the CPU
while the kernel runs asynchronously (jax-ml/jax#37830), so refilling it before the result is
ready changes the result; the ``jaxhinf`` wrappers take care of this (``jaxhinf/_host.py``).
"""

from ._batch import broadcast_apply as broadcast_apply
from ._c2d import c2d_zoh as c2d_zoh
from ._freqresp import freqresp as freqresp
from ._freqresp import sigma_max as sigma_max
from ._golden import golden_section_max as golden_section_max
from ._hinf import peak_gain as peak_gain
from ._linf import STATUS_CONVERGED as STATUS_CONVERGED
from ._linf import STATUS_MAX_ITER as STATUS_MAX_ITER
from ._linf import STATUS_NONFINITE as STATUS_NONFINITE
from ._linf import STATUS_POLE as STATUS_POLE
from ._linf import segment_finish as segment_finish
from ._linf import segment_levels as segment_levels
from ._linf import segment_peak as segment_peak
from ._linf import segment_setup as segment_setup
from ._local_fit import local_descriptor as local_descriptor
from ._local_fit import local_fit as local_fit
from ._local_fit import local_frf as local_frf
from ._local_fit import lstsq as lstsq
from ._local_shared import LocalFit as LocalFit
from ._markov import free_response_core as free_response_core
from ._markov import markov as markov
from ._markov import matrix_powers as matrix_powers
from ._simulate import default_block_length as default_block_length
from ._simulate import simulate as simulate
from ._status import STATUS_WORDS as STATUS_WORDS
from ._status import status_code as status_code
from ._toeplitz import lifted_matrix as lifted_matrix
from ._toeplitz import toeplitz_matvec as toeplitz_matvec
from ._toeplitz import toeplitz_rmatvec as toeplitz_rmatvec
from ._windows import gather_windows as gather_windows
from ._windows import shared_window_run as shared_window_run
from ._windows import window_excitation as window_excitation
from ._windows import window_starts as window_starts

__all__ = [
    "STATUS_CONVERGED",
    "STATUS_MAX_ITER",
    "STATUS_NONFINITE",
    "STATUS_POLE",
    "STATUS_WORDS",
    "LocalFit",
    "broadcast_apply",
    "c2d_zoh",
    "default_block_length",
    "free_response_core",
    "freqresp",
    "gather_windows",
    "golden_section_max",
    "lifted_matrix",
    "local_descriptor",
    "local_fit",
    "local_frf",
    "lstsq",
    "markov",
    "matrix_powers",
    "peak_gain",
    "segment_finish",
    "segment_levels",
    "segment_peak",
    "segment_setup",
    "shared_window_run",
    "sigma_max",
    "simulate",
    "status_code",
    "toeplitz_matvec",
    "toeplitz_rmatvec",
    "window_excitation",
    "window_starts",
]
