"""The help formatter of every sub-command: the module docstring as written, and each option's
default appended to its help (units are in the help texts)."""

from __future__ import annotations

import argparse

__all__ = ["HelpFormatter"]


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Raw description + ``(default: X)`` on every option."""
