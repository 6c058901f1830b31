"""Argument types of the command line: each raises ``argparse.ArgumentTypeError`` (exit status 2)."""

from __future__ import annotations

import argparse

import numpy as np


def int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers such as 2,2,2, got {text!r}"
        ) from None
    if any(v < 0 for v in values):
        raise argparse.ArgumentTypeError(f"orders must be >= 0, got {text!r}")
    return values


def nonnegative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return v


def line_range(text: str) -> tuple[int, int]:
    parts = text.split(":")
    try:
        a, b = (int(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected FIRST:LAST (DFT line numbers, both included) such as 5:450, got {text!r}"
        ) from None
    if not 1 <= a < b:
        raise argparse.ArgumentTypeError(f"need 1 <= FIRST < LAST, got {text!r}")
    return a, b


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (np.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v
