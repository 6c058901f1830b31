"""The ``jaxhinf`` command line: one module per subcommand, the parser and registry in ``_main``.

Subcommands: ``_avis`` (the main study, with ``_avis_study``), ``_estimate`` (local models and
the certified peak from measured data, read by ``_data_io``), ``_montecarlo``, ``_demo`` (with
``_demo_command``) and ``_bench``; argument types in ``_argtypes``, the parser in ``_parser``.
"""

from ._main import COMMANDS as COMMANDS
from ._main import main as main
