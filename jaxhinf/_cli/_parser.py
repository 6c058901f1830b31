"""The command line's parser class and its usage error (one line, exit status 2)."""

from __future__ import annotations

import argparse

from .._errors import InputError


class UsageError(InputError):
    """A command-line request that cannot be carried out as given."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (status 2), not usage plus a line."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")
