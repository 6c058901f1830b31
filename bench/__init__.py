"""Benchmark harness of jaxhinf: ``python -m bench [NAME...] [--quick]``.

Every module ``bench/<name>.py`` not starting with ``_`` exposes ``run(quick: bool) -> dict``;
the harness runs it, writes ``bench/results/<name>.json`` and regenerates ``bench/RESULTS.md``.
"""
