"""Power iterations (Oomen et al. 2014, Procedures 1 and 2): the state machine, its result and the two drivers.

``_core`` is the pure state machine (configuration, state, updates (17) and (22), Lanczos);
``_result`` builds the configuration and the result; ``_functional`` runs it on an experiment
(:func:`power_iteration`); ``_asktell`` drives it one experiment at a time (:class:`PowerIteration`).
Whether a result can be trusted: ``_convergence`` (settled or not), ``_record_length`` (how
far below the H-infinity norm the finite-time norm at ``N`` lies) and ``_warnings`` (the
verdicts as sentences).
"""

from ._asktell import PowerIteration as PowerIteration
from ._convergence import CONVERGENCE_RTOL as CONVERGENCE_RTOL
from ._convergence import CONVERGENCE_WINDOW as CONVERGENCE_WINDOW
from ._functional import power_iteration as power_iteration
from ._record_length import SHORT_RECORD as SHORT_RECORD
from ._result import STATUS_MESSAGES as STATUS_MESSAGES
from ._result import PowerIterationResult as PowerIterationResult
