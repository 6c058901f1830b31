"""
Procedure 2 on a 2x2 motion system (Oomen et al., Figs. 11-13)
==============================================================

The H-infinity norm of the lightly damped two-mass system ``jaxhinf.plants.two_mass`` is
estimated from noisy experiments only, starting from white noise: Procedure 2 with estimator
(22) as published (``method="paper"``) and its Krylov acceleration (``method="lanczos"``). Every
experiment of the paper run is recorded with the ask/tell driver
:class:`jaxhinf.PowerIteration`; the figures show the measured inputs and outputs of iterations
1, 3 and 40 (Fig. 11), their power spectral densities (Fig. 12) and the estimate per iteration
against SLICOT's value (Fig. 13).

What follows ran while the site was built: ``python examples/power_iteration_mimo.py --quick``,
its printed tables and its figures (the whole script is at the end of the page).

"""

# sphinx_gallery_thumbnail_number = 2
import importlib.util
import tempfile
from pathlib import Path

# sphinx-gallery runs this in docs/gallery; the checkout is the first folder with examples/
ROOT = next(p for p in (Path.cwd(), *Path.cwd().parents) if (p / "examples").is_dir())
spec = importlib.util.spec_from_file_location("power_iteration_mimo", ROOT / "examples" / "power_iteration_mimo.py")
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)

OUT = Path(tempfile.mkdtemp(prefix="jaxhinf-gallery-"))  # the figures shown below
status = example.main(["--quick", "--out", str(OUT)])
assert status == 0, "the example's own checks failed (see its last line)"

# %%
# The script
# ----------
#
# ``examples/power_iteration_mimo.py``, as it is in the repository:
#
# .. literalinclude:: ../../examples/power_iteration_mimo.py
#    :language: python
