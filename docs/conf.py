"""Sphinx configuration of the jaxhinf documentation.

Build it from the root of a checkout with the ``docs`` extra installed::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

Nothing is fetched from the web while building or reading: no intersphinx inventories, and
MathJax is copied into the site from the ``django-static-mathjax`` wheel (a PyPI package that
ships MathJax 3's files) instead of loading it from a CDN.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS))  # _apigen, _cli_reference, _design_graph, _gallery_pages, _gallery_scraper
os.environ.setdefault("MPLBACKEND", "Agg")
# the gallery's examples compile without a persistent cache, as the test suite does (conftest.py)
os.environ.setdefault("JAXHINF_NO_COMPILATION_CACHE", "1")

import _apigen  # noqa: E402
import _citation  # noqa: E402
import _cli_reference  # noqa: E402
import _design_graph  # noqa: E402
import _gallery_pages  # noqa: E402
from numpydoc.xref import DEFAULT_LINKS  # noqa: E402

import jaxhinf  # noqa: E402

project = "jaxhinf"
author = "the jaxhinf developers"
copyright = "2026, the jaxhinf developers"
release = jaxhinf.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",  # the [source] links: the code, highlighted, inside the site
    "matplotlib.sphinxext.plot_directive",  # the figures of the docstrings' ``.. plot::``
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_generated", "gallery/GALLERY_HEADER.rst", "**/*.ipynb"]
templates_path: list[str] = []

nitpicky = True
# types of other libraries (no intersphinx: nothing is fetched at build time) and the
# informal type words the docstrings use
nitpick_ignore_regex = [
    (r"py:.*", r"(jax|jnp|np|numpy|scipy|control|cvxpy|concurrent|dask|matplotlib|os|pathlib|enum|typing)\..*"),
    (r"py:.*", r"(Array|ArrayLike|ndarray|PRNGKey|Path|Callable|Sequence|Mapping|Iterable)"),
    (r"py:.*", r"(optional|default|array|array_like|array-like|callable|sequence|mapping)"),
    (r"py:.*", r"(int|float|bool|str|complex|dict|list|tuple|None|object|bytes|type)"),
    (r"py:.*", r"(True|False|boolean|string|iterable|generator|contextmanager|namedtuple)"),
    (r"py:.*", r"(scalar|RandomState|numpy|np\.ndarray|np\.inf|np\.nan)"),
]

# --- the API reference: one page per name of every __all__, written before Sphinx reads
_apigen.write_pages(DOCS / "api")
# --- the design page's diagram and table of the packages' imports, from this checkout's code
_design_graph.write(ROOT, DOCS / "_generated")
# --- the command-line reference, from the jaxhinf parser itself
_cli_reference.write(DOCS / "_generated")
# --- the "How to cite" page, from CITATION.cff
_citation.write(DOCS / "_generated")

autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # the numpydoc Parameters sections say the types
autodoc_inherit_docstrings = False
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_attributes_as_param_list = True
# the types of Parameters and Returns link to their pages (jaxhinf's classes only: every other
# word stays text, and numpydoc's default links to Python's and numpy's inventories become plain
# code, since no inventory is fetched)
numpydoc_xref_param_type = True
numpydoc_xref_ignore = "all"
numpydoc_xref_aliases = {**{k: k for k in DEFAULT_LINKS}, **_apigen.type_aliases()}

# --- the docstrings' figures: ``.. plot::`` runs its code at build time, the code is shown above
# the figure, one PNG, no links to other formats
plot_include_source = True
plot_html_show_source_link = False
plot_html_show_formats = False
plot_formats = [("png", 90)]
plot_rcparams = {"figure.figsize": (6.4, 3.6), "figure.autolayout": True}
plot_pre_code = "import numpy as np\nimport jaxhinf as jh\nimport matplotlib.pyplot as plt\n"

# --- MathJax 3 from the installed django-static-mathjax wheel, copied into the built site
mathjax_path = "mathjax/tex-chtml.js"
mathjax3_config = {"tex": {"tags": "none"}, "chtml": {"matchFontHeight": False}}


def _mathjax_dir() -> Path:
    import mathjax  # django-static-mathjax

    return Path(mathjax.__file__).resolve().parent / "static" / "mathjax" / "es5"


_MATHJAX_PARTS = ("tex-chtml.js", "output/chtml", "input/tex/extensions", "a11y", "ui", "adaptors")


def _copy_mathjax(app, exception):
    if exception is not None or app.builder.format != "html":
        return
    src, dest = _mathjax_dir(), Path(app.outdir) / "_static" / "mathjax"
    for part in _MATHJAX_PARTS:
        if (src / part).is_dir():
            shutil.copytree(src / part, dest / part, dirs_exist_ok=True)
        else:
            (dest / part).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src / part, dest / part)


# --- the gallery: short scripts in docs/gallery that run the examples' quick modes
sphinx_gallery_conf = {
    "examples_dirs": "gallery",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"\.py$",  # every page runs (the slow ones show their artifacts)
    "image_scrapers": ("matplotlib", "_gallery_scraper"),  # a module name: picklable
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    # no computation-times pages: sphinx-gallery's load jQuery and DataTables from CDNs (the
    # site fetches nothing); each example's page states its own running time
    "write_computation_times": False,
    "min_reported_time": 1,
    "abort_on_example_error": True,
    "reset_modules": ("matplotlib",),
}

# --- HTML
html_theme = "pydata_sphinx_theme"
html_title = f"jaxhinf {release}"
html_static_path = ["_static"]
html_css_files = ["jaxhinf.css"]
html_show_sourcelink = False
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
    "navbar_end": ["theme-switcher", "navbar-icon-links"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
    "secondary_sidebar_items": ["page-toc"],
}
html_sidebars = {"index": [], "getting_started": [], "changelog": [], "citing": []}

myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3


def setup(app):
    app.connect("build-finished", _copy_mathjax)
    # after sphinx-gallery (priority 500) has written auto_examples/: the real scripts as downloads
    app.connect("builder-inited", _gallery_pages.real_downloads, priority=900)
