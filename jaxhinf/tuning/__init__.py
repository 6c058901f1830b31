"""Iterative data-driven controller tuning (IDDA) with NN gradients and actuator constraints.

Radac, Precup, Petriu, Preitl, *Iterative data-driven controller tuning with actuator
constraints and reduced sensitivity* ([R] in the docstrings): the closed loop of [R] Sec. V,
NARX NN models trained by norm-optimal ILC [R (9)–(18)], gradients from perturbed references
[R (5)–(8)], second-order information [R (19)–(23)], the reduced-sensitivity cost
[R (24)–(27)], quadratic penalties [R (28)–(32)], the IDDA steps [R] S1–S5 with steepest
descent [R (33)] or BFGS; IFT, SPSA and the exact ``jax.grad`` gradient as baselines.
"""

from ._arx import ARXModel as ARXModel
from ._baselines import BaselineResult as BaselineResult
from ._baselines import exact_cost as exact_cost
from ._baselines import ift as ift
from ._baselines import spsa as spsa
from ._closed_loop import ClosedLoopData as ClosedLoopData
from ._closed_loop import paper_reference as paper_reference
from ._closed_loop import run_closed_loop as run_closed_loop
from ._gradient import CostEstimate as CostEstimate
from ._gradient import Sensitivities as Sensitivities
from ._gradient import active_set as active_set
from ._gradient import cost_and_gradient as cost_and_gradient
from ._gradient import estimate_sensitivities as estimate_sensitivities
from ._gradient import perturbed_references as perturbed_references
from ._idda import idda as idda
from ._idda_asktell import IDDA as IDDA
from ._idda_options import CostOptions as CostOptions
from ._idda_options import ModelOptions as ModelOptions
from ._idda_options import SafeguardOptions as SafeguardOptions
from ._idda_options import StepOptions as StepOptions
from ._idda_result import STATUS as STATUS
from ._idda_result import IDDAHistory as IDDAHistory
from ._idda_result import IDDAResult as IDDAResult
from ._identify import ClosedLoopModels as ClosedLoopModels
from ._identify import identify_closed_loop as identify_closed_loop
from ._nn import NNModel as NNModel
from ._nn import TrainingResult as TrainingResult
from ._nn import train_narx as train_narx

__all__ = [
    "IDDA",
    "STATUS",
    "ARXModel",
    "BaselineResult",
    "ClosedLoopData",
    "ClosedLoopModels",
    "CostEstimate",
    "CostOptions",
    "IDDAHistory",
    "IDDAResult",
    "ModelOptions",
    "NNModel",
    "SafeguardOptions",
    "Sensitivities",
    "StepOptions",
    "TrainingResult",
    "active_set",
    "cost_and_gradient",
    "estimate_sensitivities",
    "exact_cost",
    "idda",
    "identify_closed_loop",
    "ift",
    "paper_reference",
    "perturbed_references",
    "run_closed_loop",
    "spsa",
    "train_narx",
]
