"""The simulation benchmark's table: one row per method, and the notes that say how to read it."""

from __future__ import annotations

COLUMNS = [
    "method",
    "N",
    "batch",
    "ms / experiment",
    "speed-up vs the faster lfilter",
    "speed-up vs forced_response",
    "rel. error vs dlsim",
    "note",
]


def row(method, N, M, t, t_lf, t_fr, err, note=""):
    """A table row: ``t`` seconds per experiment against the lfilter and forced_response times."""
    return [
        method,
        N,
        M,
        t * 1e3,
        (t_lf / t) if t_lf else None,
        (t_fr / t) if t_fr else None,
        err,
        note,
    ]


def case_table(name: str, c) -> dict:
    """The table of one case (``c``: the case's shared state, its rows filled)."""
    return {
        "title": f"{name}: order {c.n}, {c.p}x{c.q}, batch {c.M}, N = {c.N}",
        "columns": COLUMNS,
        "rows": c.rows,
        "notes": [
            "speed-up = time per experiment of the faster of the lfilter loop and lfilter "
            "along the batch axis / this row's time per experiment; the dense-size rows compare "
            "with the lfilter loop at the dense size.",
            "jh.simulate rows time what users call (numpy in, numpy out, in the process's "
            "default environment); kernels.simulate rows time the kernel on arrays already on "
            "the device; floor rows are lower bounds, not methods.",
            "rel. error = max |y - y_ref| / max |y_ref| on the first experiments, y_ref from "
            "scipy.signal.dlsim in float64 (float32 rows: expect ~1e-6).",
        ],
    }
