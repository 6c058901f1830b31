"""The active vibration isolation system (AVIS): a physical, differentiable model and ``C_exp``.

Oomen, van der Maas, Rojas, Hjalmarsson, *Iterative data-driven H-infinity norm estimation of
multivariable systems with application to robust active vibration isolation*, IEEE TCST 2014
([O14]), Sec. II-A ([O14 (1)-(3)], [O14] Figs. 1-4) and Secs. V-VI ([O14] Fig. 9, Table I). The figures of the real set-up
(mass, inertias, module offsets, isolator stiffness and damping, ``K_act``, ``K_sens``, the
geophone filter ``F`` and the experimental controller ``C_exp``) come from
``shared/data/avis_setup.json`` (read from E. Geerardyn's PhD thesis, VUB 2017); the package
carries that file as data (``_figures.py`` reads it), and :meth:`AVISParams.from_json` reads
any other copy of it.

What the JSON does not give, and is therefore our reading (see :class:`AVISParams`): where
each motor and geophone sits and acts (reconstructed from ``K_act`` and ``K_sens``, which it
reproduces to their four printed digits), the geophone's own dynamics, the flexible payload
modes, the amplifier bandwidth and the meaning of the polarity vectors.
"""

from ._controller import avis_controller, avis_controller_coefficients
from ._figures import CARTESIAN, TS, ZPHI
from ._model import (
    OUTPUTS,
    actuator_geometry,
    avis,
    avis_mechanics,
    module_positions,
    sensor_geometry,
)
from ._params import AVISParams, avis_params

__all__ = [
    "CARTESIAN",
    "OUTPUTS",
    "TS",
    "ZPHI",
    "AVISParams",
    "actuator_geometry",
    "avis",
    "avis_controller",
    "avis_controller_coefficients",
    "avis_mechanics",
    "avis_params",
    "module_positions",
    "sensor_geometry",
]
