"""The lightly damped 2x2 two-mass system of ``jaxhinf demo``, the README and the examples."""

from __future__ import annotations

import numpy as np

from .._system._statespace import StateSpace, c2d


def two_mass(dt: float = 1e-3) -> StateSpace:
    """Two masses (1 kg, 0.5 kg) coupled by a spring, both forced; zero-order hold at ``dt``.

    ``m1 = 1``, ``m2 = 0.5`` kg, ``k1 = 4e3`` N/m to the ground, ``k12 = 2e4`` N/m between the
    masses, dampers ``c1 = 20`` and ``c12 = 4`` N s/m. Inputs: the forces on the two masses (N);
    outputs: the position of mass 1 and the spring elongation (mm). The outputs are not
    collocated with the inputs, so ``G(z) != G(z)^T`` and the transposed experiments of
    [O14 (21)] matter. At the default ``dt`` its H-infinity norm (SLICOT) is 1.4465 mm/N at
    8.01 Hz; the second resonance peaks at 0.49 mm/N near 39 Hz, far below the Nyquist
    frequency.

    Parameters
    ----------
    dt : float, optional
        Sample time in seconds (default 1 ms).

    Returns
    -------
    G : StateSpace
        The discrete-time 2x2 system with 4 states (forces in N to displacements in mm).

    See Also
    --------
    jaxhinf.power_iteration : the data-driven estimate of its H-infinity norm.
    jaxhinf.hinf_norm : the model-based norm quoted above.
    avis : the paper's larger MIMO case study.

    Examples
    --------
    >>> import jaxhinf as jh
    >>> from jaxhinf import plants
    >>> G = plants.two_mass()
    >>> G.shape, G.n_states, G.dt
    ((2, 2), 4, 0.001)
    >>> res = jh.hinf_norm(G)
    >>> round(float(res.gamma), 3), round(float(res.frequency_hz), 2)  # mm/N at Hz
    (1.447, 8.01)
    """
    m1, m2, k1, k12, c1, c12 = 1.0, 0.5, 4.0e3, 2.0e4, 20.0, 4.0
    M = np.diag([m1, m2])
    K = np.array([[k1 + k12, -k12], [-k12, k12]])
    Cd = np.array([[c1 + c12, -c12], [-c12, c12]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, Cd)]])
    B = np.vstack([np.zeros((2, 2)), np.linalg.inv(M)])
    C = np.hstack([np.array([[1.0, 0.0], [-1.0, 1.0]]), np.zeros((2, 2))]) * 1e3
    return c2d(StateSpace(A, B, C, np.zeros((2, 2)), dt=None), dt)
