r"""What the command line needs before anything heavy is imported: the default cache
folder and the check for an optional dependency (re-exported by :mod:`pkpbo.pipeline`)."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_CACHE = Path("pkpbo-cache")


class MissingExtraError(ImportError):
    r"""An optional dependency is not installed; the message names the extra."""


def require_extra(module: str, extra: str, purpose: str) -> None:
    r"""Import ``module`` or raise :class:`MissingExtraError` naming ``extra``.

    Args:
        module: The module to import, e.g. ``"glis"``.
        extra: The project's extra that installs it, e.g. ``"bench"``.
        purpose: What needs it, for the message.
    """
    try:
        __import__(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{purpose} needs the '{extra}' extra ({module} is not importable: {exc}); "
            f"install it with: pip install 'botorch-pkpbo[{extra}]'"
        ) from exc


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    r"""Plain-text help: descriptions and epilogs as written (the method list keeps its
    lines), and every option's default after its help unless the help names it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (
            "default" in text
            or any(default is absent for absent in (None, False, argparse.SUPPRESS))
            or default == ""
            or not action.option_strings
            or isinstance(action, argparse._HelpAction)
        ):
            return action.help
        return f"{text} (default: %(default)s)".lstrip()


def plain_text(text: str) -> str:
    r"""A docstring's reST made plain for a terminal (literals without their backticks)."""
    return text.replace("``", "")
