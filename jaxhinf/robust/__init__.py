"""Robust-control layer around the data-driven H-infinity estimate ([O14] Sec. IV).

The four-block closed loop ``T(P, C)`` of [O14 (8)] and the criterion [O14 (7)] with the
weights of [O14] Sec. II-C; normalized, weighted-normalized and robust-control-relevant coprime
factorizations (Oomen & Bosgra 2012, ref. [20] of the paper); the control-relevant nominal
model [O14 (25)]; the dual-Youla model set [O14 (27)] with ``Delta_o`` of [O14 (29)] and the
worst-case bound [O14 (28)]; [O14] Procedure 4, the experiment on ``Delta_o`` through the
closed loop [O14 (30)-(31)], usable as the experiment of :func:`jaxhinf.power_iteration`; the
controllers of [O14] Table I (H-infinity and D-K synthesis); and the AVIS study end to end.

[O14]: T. Oomen, R. van der Maas, C. R. Rojas and H. Hjalmarsson, "Iterative data-driven H∞
norm estimation of multivariable systems with application to robust active vibration
isolation," IEEE Trans. Control Syst. Technol., 2014, doi:10.1109/TCST.2014.2303047.
"""

from ._coprime import CoprimeFactorization as CoprimeFactorization
from ._coprime import normalized_lcf as normalized_lcf
from ._coprime import normalized_rcf as normalized_rcf
from ._coprime import robust_control_relevant_factorization as robust_control_relevant_factorization
from ._coprime import weighted_normalized_factorization as weighted_normalized_factorization
from ._coprime import weighted_normalized_lcf as weighted_normalized_lcf
from ._dual_youla import DualYoula as DualYoula
from ._dual_youla import WorstCaseResult as WorstCaseResult
from ._dual_youla import dual_youla as dual_youla
from ._dual_youla import random_delta as random_delta
from ._four_block import CriterionResult as CriterionResult
from ._four_block import criterion as criterion
from ._four_block import four_block as four_block
from ._four_block import internally_stable as internally_stable
from ._four_block import weighted_four_block as weighted_four_block
from ._procedure4 import ClosedLoopExperiment as ClosedLoopExperiment
from ._procedure4 import DualYoulaExperiment as DualYoulaExperiment
from ._procedure4 import closed_loop_experiment as closed_loop_experiment

# isort: split
from ._generalized_plants import four_block_generalized_plant as four_block_generalized_plant
from ._generalized_plants import uncertain_generalized_plant as uncertain_generalized_plant
from ._hinf_assumptions import check_hinf_assumptions as check_hinf_assumptions
from ._hinf_synthesis import SynthesisResult as SynthesisResult
from ._hinf_synthesis import hinf_controller as hinf_controller
from ._hinf_synthesis import hinf_synthesis as hinf_synthesis
from ._mu import RobustPerformance as RobustPerformance
from ._mu import RobustSynthesisResult as RobustSynthesisResult
from ._mu import robust_synthesis as robust_synthesis
from ._mu import worst_case_performance as worst_case_performance
from ._nominal import NominalFit as NominalFit
from ._nominal import control_relevant_fit as control_relevant_fit
from ._reduction import balanced_truncation as balanced_truncation

# isort: split
from ._avis_study import AVIS_QUICK_SIZES as AVIS_QUICK_SIZES
from ._avis_study import PAPER_TABLE_I as PAPER_TABLE_I
from ._avis_study import avis_setup as avis_setup
from ._avis_study import avis_study as avis_study
from ._avis_study import write_avis_report as write_avis_report

__all__ = [
    "AVIS_QUICK_SIZES",
    "PAPER_TABLE_I",
    "ClosedLoopExperiment",
    "CoprimeFactorization",
    "CriterionResult",
    "DualYoula",
    "DualYoulaExperiment",
    "NominalFit",
    "RobustPerformance",
    "RobustSynthesisResult",
    "SynthesisResult",
    "WorstCaseResult",
    "avis_setup",
    "avis_study",
    "balanced_truncation",
    "check_hinf_assumptions",
    "closed_loop_experiment",
    "control_relevant_fit",
    "criterion",
    "dual_youla",
    "four_block",
    "four_block_generalized_plant",
    "hinf_controller",
    "hinf_synthesis",
    "internally_stable",
    "normalized_lcf",
    "normalized_rcf",
    "random_delta",
    "robust_control_relevant_factorization",
    "robust_synthesis",
    "uncertain_generalized_plant",
    "weighted_four_block",
    "weighted_normalized_factorization",
    "weighted_normalized_lcf",
    "worst_case_performance",
    "write_avis_report",
]
