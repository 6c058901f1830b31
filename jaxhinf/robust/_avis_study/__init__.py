"""The AVIS uncertainty-modelling study of [O14] (Oomen et al. 2014), Secs. II, IV-VI, end to end.

1. The true plant ``P_o``: the 2x2 (z, phi) AVIS model (:func:`jaxhinf.plants.avis`), ``C^exp``
   of the set-up, the loop-shaping weights of [O14] Sec. II-C, ``W = diag(W2, W1^-1)``,
   ``V = diag(W2^-1, W1)`` with ``W1 = I``, ``W2 = diag(19.9, 11.75) C^exp``.
2. The nominal model ``P^`` of order 8 (Step I): the control-relevant fit [O14 (25)], or SLICOT
   AB09AD balanced truncation; the fit used is reported.
3. The dual-Youla set [O14 (27)] around ``P^`` with ``C^exp``, ``Delta_o`` of [O14 (29)], its
   H-infinity norm (SLICOT AB13DD: the truth), the bound [O14 (28)]
   ``J(P_o, C^exp) <= J(P^, C^exp) + gamma`` (``_setup``).
4. Data-driven estimates of ``gamma = ||Delta_o||_inf``, every experiment through the noisy closed
   loop of [O14] Procedure 4 [O14 (30)-(31)]: the FRF grid, local rational models with the KYP
   peak [TO (5)], [O14] Procedure 2 and its Lanczos variant (``_run``).
5. [O14] Table I (``_table``), the figures (``_figures``) and the report (``_report``).

``jaxhinf avis`` and ``examples/avis_uncertainty.py`` both run this.
"""

from ._report import write_avis_report as write_avis_report
from ._run import AVIS_QUICK_SIZES as AVIS_QUICK_SIZES
from ._run import avis_study as avis_study
from ._setup import PAPER_TABLE_I as PAPER_TABLE_I
from ._setup import avis_setup as avis_setup
