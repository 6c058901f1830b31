"""Model order reduction: balanced truncation (SLICOT AB09AD)."""

from __future__ import annotations

import numpy as np

from .._errors import InputError, SolverError, UnstableSystemError
from .._system._statespace import StateSpace, SystemLike
from ._util import check_system, mats, ss


def balanced_truncation(sys: SystemLike, order: int) -> StateSpace:
    """Balanced truncation of a stable discrete-time system (SLICOT AB09AD, square-root method).

    Parameters
    ----------
    sys : StateSpace
        A stable discrete-time system (anything :func:`jaxhinf.as_statespace` takes).
    order : int
        The largest state dimension of the result; fewer states are kept where the Hankel
        singular values beyond them are zero to machine precision.

    Returns
    -------
    reduced : StateSpace
        The truncated system (``sys`` itself when it has at most ``order`` states), with
        ``sys``'s sample time and feedthrough; its H-infinity error is at most twice the sum
        of the discarded Hankel singular values.

    Raises
    ------
    UnstableSystemError
        If ``sys`` has a pole on or outside the unit circle.
    SolverError
        If AB09AD fails.

    See Also
    --------
    control_relevant_fit : a nominal model fitted for control (it reduces by this in step 2).
    NominalFit : what the control-relevant fit returns.
    avis_setup : the AVIS study, with ``fit="balanced"`` the truncation as nominal model.
    jaxhinf.hinf_norm : the error bound checked on a reduced model.

    Examples
    --------
    >>> import numpy as np, jaxhinf as jh, jaxhinf.robust as rb
    >>> A = np.diag([0.9, 0.5, -0.2])
    >>> G = jh.StateSpace(A, np.ones((3, 1)), np.array([[1.0, 1e-9, 1e-9]]), np.zeros((1, 1)))
    >>> rb.balanced_truncation(G, 1).n_states
    1
    """
    from slycot import ab09ad

    sys = check_system("sys", sys)
    if not isinstance(order, int | np.integer) or isinstance(order, bool) or order < 0:
        raise InputError(f"order must be an integer >= 0, got {order!r}")
    A, B, C, D = mats(sys)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if n <= order:
        return sys
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise UnstableSystemError("sys must be stable for balanced truncation")
    try:
        nr, Ar, Br, Cr, _ = ab09ad("D", "B", "N", n, m, p, A, B, C, nr=order, tol=0.0)[:5]
    except Exception as err:  # slycot raises its own SlycotArithmeticError/ValueError types
        raise SolverError(f"balanced truncation (SLICOT AB09AD) failed: {err}") from err
    return ss(Ar[:nr, :nr], Br[:nr], Cr[:, :nr], D, sys.dt)
