"""Measurement campaigns through files (``jaxhinf campaign``): Procedures 1, 2 and 4 of Oomen et
al. (2014) and multisines, one experiment at a time on any rig that reads an excitation file and
writes a record.

``_spec`` (the description and its validation), ``_files`` (excitation and record formats),
``_store`` (the locked, atomic directory), ``_systems`` (saved systems), ``_campaign`` (the
campaign itself, ``Campaign``), ``_rig`` (the simulated rig, ``CampaignRig``).
"""

from ._campaign import Campaign as Campaign
from ._campaign import Excitation as Excitation
from ._rig import CampaignRig as CampaignRig
from ._spec import CampaignSpec as CampaignSpec
from ._systems import load_system as load_system
from ._systems import save_system as save_system

__all__ = ["Campaign", "CampaignRig", "CampaignSpec", "Excitation", "load_system", "save_system"]
