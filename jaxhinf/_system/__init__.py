"""Systems: the state-space pytree, conversions, interconnections and frequency responses."""

from ._freqresp import freqresp as freqresp
from ._freqresp import sigma_max as sigma_max
from ._interconnect import append as append
from ._interconnect import feedback as feedback
from ._interconnect import lft as lft
from ._interconnect import parallel as parallel
from ._interconnect import series as series
from ._statespace import StateSpace as StateSpace
from ._statespace import as_statespace as as_statespace
from ._statespace import c2d as c2d
from ._statespace import is_stable as is_stable
