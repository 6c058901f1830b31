"""The experimental controller ``C_exp`` of the set-up ([O14] Sec. II-A, [O14] Fig. 14)."""

from __future__ import annotations

import math

import numpy as np

from ..._checks import check_choice
from ..._system._statespace import StateSpace
from ._figures import FIGURES, TS


def avis_controller_coefficients() -> dict:
    """The transfer functions of ``C_exp`` as stored (``experimental_controller``).

    Returns
    -------
    coefficients : dict
        ``translation_num`` and ``rotation_num`` (``(b0, b1)`` of ``b0 z + b1``, highest
        power first) and the common ``den`` ``(1, -a)`` of ``z - a``, tuples of floats from
        ``avis_setup.json``.

    See Also
    --------
    avis_controller : the controller as a state-space system.

    Examples
    --------
    >>> from jaxhinf import plants
    >>> plants.avis_controller_coefficients()["den"]
    (1.0, -0.8282)
    """
    f = FIGURES
    return {
        "translation_num": tuple(f["translation_tf_num"]),
        "rotation_num": tuple(f["rotation_tf_num"]),
        "den": tuple(f["controller_tf_den"]),
    }


def avis_controller(kind: str = "zphi") -> StateSpace:
    """The experimental controller ``C_exp`` of [O14] Sec. II-A and [O14] Fig. 14.

    Discrete (``Ts = 1 ms``), diagonal: each translation has
    ``(4.9821e-3 z + 4.6787e-3) / (z - 0.8282)`` and each rotation
    ``(0.88595e-3 z + 0.83201e-3) / (z - 0.8282)`` (JSON ``experimental_controller``, the
    transfer functions taken as the exact figures). It is meant for negative feedback,
    ``u = -C_exp y`` ([O14 (3)], ``P_o (I + C P_o)^{-1}``) [1]_: with the default
    :func:`avis` both the 2x2 and the 6x6 loops are stable and the suspension peaks drop by
    about 14 dB (z) and 16 dB (phi); [O14] Fig. 4 shows about 10 dB in z.

    Realization: one state per channel, ``A = 0.8282``, ``B = C = sqrt(b1 + a b0)``,
    ``D = b0``: that is ``B = C = 93.834e-3`` and ``39.570e-3``, ``D = 4.9821e-3`` and
    ``0.88595e-3``, the state-space figures of the JSON note to their printed digits
    (93.83e-3, 39.57e-3, 4.982e-3, 0.886e-3) except its ``A = 0.8288``, which disagrees with
    the transfer functions' pole 0.8282 (with 0.8288, ``B C`` would give 93.86e-3; we take the
    note's 0.8288 for a misprint).

    Parameters
    ----------
    kind : {"zphi", "cartesian"}, optional
        ``"zphi"`` (2x2: z translation, phi rotation; the default) or ``"cartesian"`` (6x6 in
        the order x, y, z, rx, ry, rz).

    Returns
    -------
    C : StateSpace
        Discrete (``dt = 1e-3`` s), diagonal, one state per channel: 2x2 for ``"zphi"``, 6x6
        for ``"cartesian"``.

    See Also
    --------
    avis_controller_coefficients : the stored transfer functions it realizes.
    avis_mechanics : the suspension it damps.
    avis : the plant it is designed for.
    jaxhinf.robust.avis_setup : its role as ``C^exp`` in the study.

    References
    ----------
    .. [1] T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven
       H∞ norm estimation of multivariable systems with application to robust active
       vibration isolation," IEEE Trans. Control Syst. Technol., 2014,
       doi:10.1109/TCST.2014.2303047. Sec. II-A, (3), Figs. 4 and 14.

    Examples
    --------
    >>> from jaxhinf import plants
    >>> C = plants.avis_controller("zphi")
    >>> C.shape, C.dt, round(float(C.B[0, 0]), 5)
    ((2, 2), 0.001, 0.09383)
    """
    check_choice("kind", kind, ("zphi", "cartesian"))
    c = avis_controller_coefficients()
    a = -c["den"][1]
    gains = []
    for num in (c["translation_num"], c["rotation_num"]):
        b0, b1 = num
        gains.append((math.sqrt(b1 + a * b0), b0))
    channels = [gains[0]] * 3 + [gains[1]] * 3 if kind == "cartesian" else gains
    bc = np.array([g[0] for g in channels])
    d = np.array([g[1] for g in channels])
    n = len(channels)
    return StateSpace(a * np.eye(n), np.diag(bc), np.diag(bc), np.diag(d), dt=TS)
