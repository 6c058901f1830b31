"""
Inter-grid estimates from local rational models (Tacx & Oomen, Figs. 5-6)
=========================================================================

A 2x2 system with two lightly damped modes, excited by an orthogonal random-phase multisine on a
coarse 3.5 Hz grid: :func:`jaxhinf.lrm` fits a local rational model at every line and
:func:`jaxhinf.local_peak` takes each model's maximum over its validity range (13). The figure
shows the true largest singular value, the local models and the at-grid points; the table
compares the at-grid and the inter-grid estimates with SLICOT's norm over noise realizations.

What follows ran while the site was built: ``python examples/local_models.py --quick``, its
printed tables and its figures.

The script, ``examples/local_models.py``:

.. literalinclude:: ../../examples/local_models.py
   :language: python
   :lines: 1-
"""

# sphinx_gallery_thumbnail_number = 1
import importlib.util
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("local_models", ROOT / "examples" / "local_models.py")
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)

OUT = Path(tempfile.mkdtemp(prefix="jaxhinf-gallery-"))  # the figures shown below
example.main(["--quick", "--out", str(OUT)])
