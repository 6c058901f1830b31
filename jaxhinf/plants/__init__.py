"""Plant models of the case studies (pure JAX simulators) and the two-mass demo system."""

from ._avis import AVISParams as AVISParams
from ._avis import avis as avis
from ._avis import avis_controller as avis_controller
from ._avis import avis_controller_coefficients as avis_controller_coefficients
from ._avis import avis_mechanics as avis_mechanics
from ._avis import avis_params as avis_params
from ._trms import TRMSParams as TRMSParams
from ._trms import TRMSVertical as TRMSVertical
from ._trms import trms_vertical as trms_vertical
from ._two_mass import two_mass as two_mass

__all__ = [
    "AVISParams",
    "TRMSParams",
    "TRMSVertical",
    "avis",
    "avis_controller",
    "avis_controller_coefficients",
    "avis_mechanics",
    "avis_params",
    "trms_vertical",
    "two_mass",
]
