"""
Bias and variance under output noise (Oomen et al., Sec. III-C3)
================================================================

The claims of Sec. III-C3 tested by Monte Carlo: the estimate from the exact eigenvector is
unbiased with a variance proportional to the noise variance, and the bias of the iterated
estimate, against the experiment length N and the signal-to-noise ratio, for ``method="paper"``
and ``method="lanczos"``.

What follows ran while the site was built: ``python examples/noise_study.py --quick``, its
printed tables and its figures (the whole script is at the end of the page).

"""

# sphinx_gallery_thumbnail_number = 1
import importlib.util
import tempfile
from pathlib import Path

# sphinx-gallery runs this in docs/gallery; the checkout is the first folder with examples/
ROOT = next(p for p in (Path.cwd(), *Path.cwd().parents) if (p / "examples").is_dir())
spec = importlib.util.spec_from_file_location("noise_study", ROOT / "examples" / "noise_study.py")
example = importlib.util.module_from_spec(spec)
spec.loader.exec_module(example)

OUT = Path(tempfile.mkdtemp(prefix="jaxhinf-gallery-"))  # the figures shown below
status = example.main(["--quick", "--out", str(OUT)])  # 0: done

# %%
# The script
# ----------
#
# ``examples/noise_study.py``, as it is in the repository:
#
# .. literalinclude:: ../../examples/noise_study.py
#    :language: python
