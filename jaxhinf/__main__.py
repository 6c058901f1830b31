"""Command line: ``jaxhinf COMMAND`` or ``python -m jaxhinf COMMAND`` (see :mod:`jaxhinf._cli`).

Commands: ``demo`` (the end-to-end study), ``estimate`` (H-infinity norm from measured
input/output data), ``bench`` (the benchmark harness of a source checkout); ``--version``.
"""

from __future__ import annotations

import sys

from ._cli._main import main as main

if __name__ == "__main__":
    sys.exit(main())
