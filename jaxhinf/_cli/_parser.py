"""The command line's parser class (its errors one line, exit status 2)."""

from __future__ import annotations

import argparse

from .._errors import UsageError as UsageError  # raised by the commands (one line, status 2)


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (status 2), not usage plus a line."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
