"""The check of an AB13DD answer against the frequency response, and the numpy grid search
that replaces a contradicted one (used by :func:`jaxhinf.hinf_norm`)."""

from __future__ import annotations

import numpy as np

#: How each ``HinfResult.method`` computed the norm, in words (for reports).
METHOD_WORDS = {
    "slicot": "SLICOT AB13DD",
    "grid": "pole-adapted grid search",
    "slicot+grid": "pole-adapted grid search (SLICOT AB13DD's answer was contradicted by the "
    "frequency response)",
}

#: Pole frequencies (those of the poles nearest the stability boundary) at which an AB13DD
#: answer is checked: one complex solve of the state dimension each.
CHECK_POLES = 64
#: An AB13DD answer is contradicted when a frequency response exceeds it by this (relative),
#: or when its own frequency's response falls short of it by :data:`CHECK_ATTAINED`.
CHECK_ABOVE = 1e-8
CHECK_ATTAINED = 1e-6


def _sigma_max_at(A, B, C, D, s: np.ndarray) -> np.ndarray:
    """``sigma_max(C (s I - A)^{-1} B + D)`` at the points ``s``, in numpy (float64)."""
    n = A.shape[0]
    R = s[:, None, None] * np.eye(n) - A
    G = C @ np.linalg.solve(R, np.broadcast_to(B, (s.size, *B.shape))) + D
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def slicot_contradiction(A, B, C, D, discrete: bool, gamma: float, w: float):
    """A frequency response that contradicts an AB13DD answer ``(gamma, w)``, or ``None``.

    The H-infinity norm is a supremum, so an attained value above ``gamma`` proves it too low
    (AB13DD stopped at a local peak), and ``sigma_max`` at its own frequency below ``gamma``
    proves it too high. Checked at ``w``, ``0``, the Nyquist frequency and the frequencies of
    the :data:`CHECK_POLES` poles nearest the boundary (where the resonant peaks are).
    On a badly conditioned, non-minimal realization AB13DD was seen to return a local peak
    0.13 % low (a 62-state dual-Youla ``Delta_o`` of the AVIS set-up, for one rounding of the
    model's balanced truncation). Returns ``(value, frequency, why)``.
    """
    if not (np.isfinite(gamma) and np.isfinite(w)) or 0 in (A.shape[0], B.shape[1], C.shape[0]):
        return None  # (the zero operator, or a static gain: AB13DD's answer is exact)
    poles = np.linalg.eigvals(A)
    if discrete:
        order = np.argsort(1 - np.abs(poles))
        freqs = np.abs(np.angle(poles[order[:CHECK_POLES]]))
        freqs = np.concatenate([[w, 0.0, np.pi], freqs])
        points = np.exp(1j * freqs)
    else:
        order = np.argsort(np.abs(poles.real) / np.maximum(np.abs(poles), 1e-300))
        freqs = np.concatenate([[w, 0.0], np.abs(poles[order[:CHECK_POLES]].imag)])
        points = 1j * freqs
    with np.errstate(all="ignore"):
        values = _sigma_max_at(A, B, C, D, points)
    if not np.all(np.isfinite(values)):
        return None
    k = int(np.argmax(values))
    if values[k] > gamma * (1 + CHECK_ABOVE):
        return float(values[k]), float(freqs[k]), "exceeds"
    if values[0] < gamma * (1 - CHECK_ATTAINED):
        return float(values[0]), float(w), "not attained"
    return None


def numpy_grid_peak(A, B, C, D, discrete: bool, w: np.ndarray) -> tuple[float, float]:
    """The largest ``sigma_max`` over the sorted grid ``w`` (rad), then a bounded search
    around each of the 8 largest local maxima, in numpy: ``(peak, frequency)``."""
    from scipy.optimize import minimize_scalar

    n = A.shape[0]
    chunk = max(1, 2**26 // (16 * n * n))

    def sigma(x):
        s = np.exp(1j * x) if discrete else 1j * x
        return np.concatenate([_sigma_max_at(A, B, C, D, s[i : i + chunk])
                               for i in range(0, s.size, chunk)])  # fmt: skip

    values = sigma(w)
    inner = np.flatnonzero((values[1:-1] >= values[:-2]) & (values[1:-1] >= values[2:])) + 1
    candidates = np.concatenate([inner, [int(np.argmax(values))]])
    best = (float(values.max()), float(w[np.argmax(values)]))
    for k in candidates[np.argsort(values[candidates])[::-1][:8]]:
        lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
        if hi <= lo:
            continue
        r = minimize_scalar(lambda x: -sigma(np.array([x]))[0], bounds=(lo, hi),
                            method="bounded", options={"xatol": 1e-13 * max(1.0, hi)})  # fmt: skip
        if -r.fun > best[0]:
            best = (float(-r.fun), float(r.x))
    return best
