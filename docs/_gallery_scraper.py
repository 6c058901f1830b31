"""A sphinx-gallery image scraper for the figures the examples write to disk.

The examples save their figures as PNG files (``--out DIR``) and close them, so the matplotlib
scraper sees none. A gallery script keeps its output folder in a global named ``OUT``; after each
code block this scraper copies the PNG files that appeared there into the gallery's image folder
and returns the reST that shows them.
"""

from __future__ import annotations

import shutil
from pathlib import Path


def png_scraper(block, block_vars, gallery_conf, **kwargs):
    from sphinx_gallery.scrapers import figure_rst

    out = block_vars["example_globals"].get("OUT")
    if out is None:
        return ""
    seen = block_vars.setdefault("jaxhinf_seen_png", set())
    new = sorted(p for p in Path(out).rglob("*.png") if p not in seen)
    rst = []
    for png, dest in zip(new, block_vars["image_path_iterator"]):
        shutil.copyfile(png, dest)
        seen.add(png)
        # one figure at a time: sphinx-gallery shows a group of figures as small thumbnails,
        # and the examples' figures are wide multi-panel ones
        rst.append(figure_rst([dest], gallery_conf["src_dir"], fig_titles=png.stem))
    return "".join(rst)


def _get_sg_image_scraper():
    """What sphinx-gallery calls for a scraper named by its module (``"_gallery_scraper"``)."""
    return png_scraper
