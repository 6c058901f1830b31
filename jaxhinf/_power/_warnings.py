"""The verdicts of a :class:`PowerIterationResult` as sentences (its ``warnings`` property).

Shared by every place that prints an estimate (the result, the campaign's ``status`` and
reports, the command line), so the same condition reads the same everywhere.
"""

from __future__ import annotations

import numpy as np

from .._checks import is_concrete
from . import _core as core
from . import _record_length
from ._convergence import CONVERGENCE_RTOL, CONVERGENCE_WINDOW


def _frequency(w: float, dt) -> str:
    return f"{w / (2 * np.pi * dt):.4g} Hz" if dt else f"{w:.4g} rad/sample"


def _count(mask: np.ndarray, n: int, what: str) -> str:
    return what if n == 1 else f"{int(mask.sum())} of {n} estimations: {what}"


def result_warnings(res) -> tuple[str, ...]:
    """Sentences naming what could make ``res.gamma`` wrong; see ``PowerIterationResult``."""
    leaves = (res.gamma, res.status, res.converged, res.relative_change, res.shortfall)
    if not all(is_concrete(x) for x in leaves):
        return ()
    status = np.asarray(res.status).reshape(-1)
    n = status.size
    converged = np.asarray(res.converged).reshape(-1)
    change = np.asarray(res.relative_change).reshape(-1)
    error = np.asarray(res.error_estimate).reshape(-1)
    stable = np.asarray(res.frequency_stable).reshape(-1)
    short = np.asarray(res.shortfall).reshape(-1)
    iters = np.asarray(res.n_iterations).reshape(-1)
    out = []
    bad = status == core.NONFINITE
    if bad.any():
        out.append(_count(bad, n, "an experiment returned NaN or Inf; the estimate is that of "
                                  "the last finite iteration"))  # fmt: skip
    unsettled = ~converged & ~bad
    if unsettled.any():
        k = int(np.argmax(unsettled))
        stop = (core.STATUS_MESSAGES[int(status[k])] if status[k] != core.RUNNING
                else "still running")  # fmt: skip
        if iters[k] < CONVERGENCE_WINDOW:
            what = (f"not converged: {int(iters[k])} iteration(s) are too few to judge "
                    f"convergence ({stop})")  # fmt: skip
        elif not error[k] <= CONVERGENCE_RTOL:
            how = (f"an estimated {error[k]:.2%} from its limit" if np.isfinite(error[k])
                   else "changing more each iteration")  # fmt: skip
            what = (f"not converged: the estimate is {how} (it changed by {change[k]:.2%} over "
                    f"the last {CONVERGENCE_WINDOW} iterations; tolerance "
                    f"{CONVERGENCE_RTOL:.0%}); {stop}")  # fmt: skip
        else:
            what = (f"not converged: the dominant frequency moved by more than one bin over "
                    f"the last {CONVERGENCE_WINDOW} iterations; {stop}")  # fmt: skip
        if n > 1:
            what += " (the first such estimation)"
        out.append(_count(unsettled, n, what))
    moving = ~stable & ~bad
    if moving.any():
        dt = _dt(res)
        hist = np.asarray(res.frequency_history).reshape(n, -1)
        k = int(np.argmax(moving))
        recent = hist[k][np.isfinite(hist[k])][-CONVERGENCE_WINDOW:]
        span = (f" ({_frequency(recent.min(), dt)} to {_frequency(recent.max(), dt)})"
                if recent.size else "")  # fmt: skip
        out.append(_count(moving, n, "the dominant frequency has not settled over the last "
                                     f"{CONVERGENCE_WINDOW} iterations{span}: it is the peak of "
                                     "the current input's spectrum, not yet the worst-case "
                                     "frequency"))  # fmt: skip
    too_short = short > _record_length.SHORT_RECORD
    if too_short.any():
        k = int(np.argmax(too_short))
        u = np.asarray(res.u).reshape((n,) + res.u.shape[-2:])[k]
        y = np.asarray(res.y).reshape((n,) + res.y.shape[-2:])[k]
        N = u.shape[-1]
        lag = float(_record_length.record_lag(u, y))
        need = _record_length.samples_needed(lag, N)
        freq = np.asarray(res.frequency).reshape(-1)[k]
        what = (f"the record is short for the peak near {_frequency(freq, _dt(res))}: the "
                f"finite-time norm at N = {N} lies an estimated {short[k]:.1%} below the "
                f"H-infinity norm (one-pole model of the peak); N >= {need} brings that under "
                f"{_record_length.SHORT_RECORD:.0%}")  # fmt: skip
        out.append(_count(too_short, n, what))
    return tuple(out)


def _dt(res):
    """The sample time a result's Hz figures imply (``None`` without one)."""
    w = np.asarray(res.frequency).reshape(-1)
    hz = np.asarray(res.frequency_hz).reshape(-1)
    ok = np.isfinite(hz) & (hz > 0) & (w > 0)
    return float(w[ok][0] / (2 * np.pi * hz[ok][0])) if ok.any() else None
