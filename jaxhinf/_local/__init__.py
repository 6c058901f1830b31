"""Frequency-domain estimates from data: FRFs, local models and their norms (Tacx & Oomen, [TO]).

Nonparametric FRFs (``_frf``); local rational/polynomial models (``_models`` the container,
``_fit`` the fits [TO (8)-(13)]); the finite-frequency L-infinity norm of each (``_linf``, with
the generalized-KYP LMIs of [TO] Theorem 1 in ``_kyp`` run by ``_executor``); per-bin peaks
(``_peak``) and the global estimate [TO (5)] (``_global``); whether it can be trusted: the
period-to-period drift test (``_periodicity``) and the spread over model choices
(``_sensitivity``). From raw records: the file reader (``_io_data``), the periods, excited
lines and band check (``_record_checks``) and the whole estimate with its checks
(``_from_records``).
"""

from ._fit import lpm as lpm
from ._fit import lrm as lrm
from ._frf import FrfEstimate as FrfEstimate
from ._frf import etfe as etfe
from ._frf import h1 as h1
from ._from_records import RecordsEstimate as RecordsEstimate
from ._from_records import hinf_from_records as hinf_from_records
from ._global import LocalHinfResult as LocalHinfResult
from ._global import hinf_from_local_models as hinf_from_local_models
from ._io_data import IOData as IOData
from ._io_data import read_io_data as read_io_data
from ._linf import LinfResult as LinfResult
from ._linf import finite_frequency_linf as finite_frequency_linf
from ._models import Descriptor as Descriptor
from ._models import LocalModels as LocalModels
from ._peak import LocalPeakResult as LocalPeakResult
from ._peak import local_peak as local_peak
from ._periodicity import PeriodicityResult as PeriodicityResult
from ._periodicity import periodicity_test as periodicity_test
from ._record_checks import band_edge_warning as band_edge_warning
from ._record_checks import detect_lines as detect_lines
from ._record_checks import detect_periods as detect_periods
from ._sensitivity import ModelSensitivity as ModelSensitivity
from ._sensitivity import model_sensitivity as model_sensitivity
