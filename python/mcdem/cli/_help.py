"""The help formatter of every sub-command: the module docstring as written, and each option's
default appended to its help (units are in the help texts). Sphinx markup of the docstrings
(``literal``, :func:`~mcdem.x.name`) is shown as plain text."""

from __future__ import annotations

import argparse
import re

__all__ = ["HelpFormatter", "plain"]

_ROLE = re.compile(r":[a-z]+:`~?([^`<]*?)(?:\s*<[^>]*>)?`")
_LITERAL = re.compile(r"``([^`]*)``")


def plain(text: str) -> str:
    """Sphinx roles reduced to their target's last name (``:func:`~a.b.f``` -> ``f``) and
    double-backquote literals to their content."""
    text = _ROLE.sub(lambda m: m.group(1).split(".")[-1] if "~" in m.group(0) else m.group(1), text)
    return _LITERAL.sub(r"\1", text)


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Raw description + ``(default: X)`` on every option, without Sphinx markup."""

    def _fill_text(self, text, width, indent):
        return super()._fill_text(plain(text), width, indent)

    def _expand_help(self, action):
        return plain(super()._expand_help(action))
