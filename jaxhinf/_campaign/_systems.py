"""Saved systems: a plant, a controller or a nominal model as a plain ``.npz`` (A, B, C, D, dt).

The campaign reads the controller and the nominal model of Procedure 4 and the simulated rig's
plant from such files; MATLAB users write them with ``save(f, 'A', 'B', 'C', 'D', 'dt')`` as a
``.mat`` file, which is read the same way. Never unpickled; shapes are checked before use.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from .._errors import InputError
from .._system import StateSpace, as_statespace

#: Largest state dimension a saved system may declare (the AVIS model has about 60).
MAX_STATES = 2000


def save_system(path, system) -> None:
    """Write a discrete-time system to ``path`` (``.npz``: arrays ``A, B, C, D`` and ``dt``).

    Parameters
    ----------
    path : str or Path
        The file to write (atomically: a reader sees the old file or the new one).
    system : StateSpace or anything :func:`jaxhinf.as_statespace` takes
        A discrete-time system (``dt`` set): campaigns run on sampled data.

    Examples
    --------
    >>> import os, tempfile, jaxhinf as jh
    >>> with tempfile.TemporaryDirectory() as d:
    ...     f = os.path.join(d, "c.npz")
    ...     jh.save_system(f, jh.StateSpace([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.01))
    ...     print(jh.load_system(f).dt)
    0.01
    """
    sys = as_statespace(system)
    if sys.dt is None:
        raise InputError("system: a saved system must be discrete-time (dt set)")
    if np.ndim(sys.A) != 2:
        raise InputError("system: a saved system must be one system, not a batch")
    arrays = {k: np.asarray(getattr(sys, k), float) for k in "ABCD"}
    arrays["dt"] = np.array(float(sys.dt))
    atomic_write(os.fspath(path), lambda f: np.savez(f, **arrays))


def load_system(path) -> StateSpace:
    """Read a system written by :func:`save_system` (or a ``.mat`` with ``A, B, C, D, dt``).

    Parameters
    ----------
    path : str or Path
        The ``.npz`` or ``.mat`` file (read without pickle; the matrices are checked).

    Raises :class:`jaxhinf.InputError` naming the file when it is not such a system.

    Examples
    --------
    >>> import os, tempfile, jaxhinf as jh
    >>> with tempfile.TemporaryDirectory() as d:
    ...     f = os.path.join(d, "p.npz")
    ...     jh.save_system(f, jh.plants.two_mass())
    ...     print(jh.load_system(f).shape)
    (2, 2)
    """
    name = os.fspath(path)
    arrays = _read_arrays(name)
    missing = [k for k in ("A", "B", "C", "D", "dt") if k not in arrays]
    if missing:
        raise InputError(f"{name}: not a saved system: no variable(s) {', '.join(missing)}")
    A, B, C, D = (np.atleast_2d(np.asarray(arrays[k])) for k in "ABCD")
    for k, X in zip("ABCD", (A, B, C, D)):
        if X.ndim != 2 or X.dtype.kind not in "biuf" or not np.all(np.isfinite(X)):
            raise InputError(f"{name}: {k} must be a finite real matrix, got {X.dtype} {X.shape}")
    n = A.shape[0]
    if A.shape == (1, 1) and B.size == 0:  # a static gain saved from MATLAB with A = []
        n = 0
    if n > MAX_STATES:
        raise InputError(f"{name}: {n} states (more than {MAX_STATES})")
    dt = np.ravel(arrays["dt"])
    if dt.size != 1 or dt.dtype.kind not in "biuf" or not (np.isfinite(dt[0]) and dt[0] > 0):
        raise InputError(f"{name}: dt must be one positive number of seconds")
    try:
        return StateSpace(A, B, C, D, dt=float(dt[0]))
    except InputError as err:
        raise InputError(f"{name}: not a valid system: {err}") from None


def _read_arrays(name: str) -> dict:
    ext = Path(name).suffix.lower()
    if not Path(name).is_file():
        raise InputError(f"{name}: no such file")
    if ext == ".mat":
        import scipy.io

        try:
            return {k: v for k, v in scipy.io.loadmat(name).items() if not k.startswith("__")}
        except Exception as err:  # scipy's parser on arbitrary bytes raises many kinds
            raise InputError(f"{name}: cannot read it as a .mat file ({err})") from None
    if ext != ".npz":
        raise InputError(f"{name}: a saved system is a .npz or .mat file, got {ext or 'no extension'!r}")
    try:
        with np.load(name, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError) as err:
        raise InputError(f"{name}: cannot read it as a .npz file ({err})") from None
