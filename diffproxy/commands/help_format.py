"""The help layout of every sub-command: each option's default shown beside its help text."""

from __future__ import annotations

import argparse

BACKBONE_WEIGHTS_HELP = ("torchvision-format VGG19 weights file (default: $DIFFPROXY_VGG19_WEIGHTS, the torch hub "
                         "cache, a download, else the measured offline fallback)")


class DefaultsShownFormatter(argparse.HelpFormatter):
    """Appends "(default: X)" to an option's help, so no option hides its default.

    Left alone: help that already states its default in words (an option whose absence means "the
    preset's" or "the graph's" says so itself), flags (their default is off), positionals.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("default" in text or not action.option_strings or action.nargs == 0
                or action.default in (None, argparse.SUPPRESS)):
            return text
        return f"{text} (default: %(default)s)"
