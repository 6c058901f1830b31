"""Saved systems: a plant, a controller or a nominal model as a plain ``.npz`` (A, B, C, D, dt).

The campaign reads the controller and the nominal model of Procedure 4 and the simulated rig's
plant from such files; MATLAB users write them with ``save(f, 'A', 'B', 'C', 'D', 'dt')`` as a
``.mat`` file (``Ts``, the name of MATLAB's ``ss`` property, is read as ``dt``; a file with only
``A, B, C, D`` takes its sample time from ``dt=``), which is read the same way. Never
unpickled; shapes are checked before use. ``jaxhinf campaign systems`` writes the files of
Procedure 4 from such files or from the built-in AVIS plant.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from .._errors import InputError
from .._system import StateSpace, as_statespace
from .._system._statespace import SystemLike

#: Largest state dimension a saved system may declare (the AVIS model has about 60).
MAX_STATES = 2000


def save_system(path: str | os.PathLike, system: SystemLike, dt: float | None = None) -> None:
    """Write a discrete-time system to ``path`` (``.npz``: arrays ``A, B, C, D`` and ``dt``).

    Parameters
    ----------
    path : str or Path
        The file to write (atomically: a reader sees the old file or the new one).
    system : StateSpace, tuple or LTI object
        A discrete-time system, anything :func:`jaxhinf.as_statespace` takes (a
        :class:`StateSpace`, a ``control.StateSpace`` or ``control.TransferFunction``, a scipy
        ``dlti`` or an ``(A, B, C, D)`` tuple): campaigns run on sampled data. A
        continuous-time one is refused (discretize it first: :func:`jaxhinf.c2d` for a
        zero-order hold, ``control.c2d(sys, dt, "tustin")`` for a controller).
    dt : float, optional
        The sample time in seconds where the system has none of its own (python-control's
        ``dt=True``, an ``(A, B, C, D)`` tuple); where it has one, ``dt`` must agree with it.

    Raises
    ------
    InputError
        A continuous-time system, a batch of systems, no sample time, or a ``dt`` that
        disagrees with the system's.

    See Also
    --------
    load_system : which reads the file back.
    Campaign : whose Procedure 4 takes the controller and the nominal model as such files.
    CampaignRig : the simulated rig, whose plant may be such a file.
    c2d : a zero-order-hold discretization, for a continuous-time plant.

    Examples
    --------
    >>> import os, tempfile, control, jaxhinf as jh
    >>> with tempfile.TemporaryDirectory() as d:
    ...     f = os.path.join(d, "c.npz")
    ...     jh.save_system(f, control.tf([0.2], [1.0, -0.5], 0.01))  # python-control
    ...     print(jh.load_system(f).dt)
    0.01
    """
    if dt is not None:
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive number of seconds, got {dt!r}")
    if _unspecified_dt(system):
        if dt is None:
            raise InputError("system: its sample time is unspecified (python-control's dt=True "
                             "or an (A, B, C, D) tuple): pass dt=SECONDS")  # fmt: skip
        sys = as_statespace(system, dt=dt)
    else:
        sys = as_statespace(system)
        if dt is not None and sys.dt is not None and abs(sys.dt - dt) > 1e-9 * dt:
            raise InputError(f"system: sample time {sys.dt} s, but dt={dt}")
    if sys.dt is None:
        raise InputError("system: a saved system must be discrete-time (dt set); discretize it "
                         "first (jh.c2d(sys, dt): zero-order hold)")  # fmt: skip
    if np.ndim(sys.A) != 2:
        raise InputError("system: a saved system must be one system, not a batch")
    arrays = {k: np.asarray(getattr(sys, k), float) for k in "ABCD"}
    arrays["dt"] = np.array(float(sys.dt))
    atomic_write(os.fspath(path), lambda f: np.savez(f, **arrays))


def _unspecified_dt(system) -> bool:
    """python-control's ``dt=True`` (discrete, sample time unspecified) or an ``(A, B, C, D)``
    tuple: :func:`as_statespace` would give both a sample time of 1 s without a word."""
    if isinstance(system, tuple | list):
        return len(system) == 4
    return getattr(system, "dt", None) is True


def load_system(path: str | os.PathLike, dt: float | None = None) -> StateSpace:
    """Read a system written by :func:`save_system` (or a ``.mat`` with ``A, B, C, D, dt``).

    Parameters
    ----------
    path : str or Path
        The ``.npz`` or ``.mat`` file (read without pickle; the matrices are checked). A
        ``.mat`` file's sample time may be named ``Ts`` (as MATLAB's ``ss`` calls it).
    dt : float, optional
        The sample time in seconds of a file that holds only ``A, B, C, D`` (the matrices of
        a discrete-time system); a file's own sample time must agree with it.

    Returns
    -------
    system : StateSpace
        The discrete-time system of the file, with its sample time ``dt``.

    Raises
    ------
    InputError
        Naming the file, when it is not such a system (missing or non-finite matrices, no
        sample time, too many states, a ``dt`` that disagrees).

    See Also
    --------
    save_system : which writes such a file.
    Campaign : whose Procedure 4 reads its controller and nominal model this way.
    CampaignRig : the simulated rig, to run a loaded plant.
    as_statespace : systems of python-control and scipy, without a file.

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
    given = None if dt is None else float(dt)
    arrays = _read_arrays(name)
    if "dt" not in arrays and "Ts" in arrays and name.lower().endswith(".mat"):
        arrays["dt"] = arrays["Ts"]
    if "dt" not in arrays and dt is not None:
        arrays["dt"] = np.asarray(dt)
    missing = [k for k in ("A", "B", "C", "D", "dt") if k not in arrays]
    if missing == ["dt"]:
        raise InputError(f"{name}: no sample time: no variable dt (or Ts); pass dt= "
                         "(jaxhinf campaign systems: --dt SECONDS)")  # fmt: skip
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
    if given is not None and abs(float(dt[0]) - given) > 1e-9 * given:
        raise InputError(f"{name}: sample time {float(dt[0]):g} s, but dt = {given:g} s was given")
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
