"""The accuracy study (``refstate-dfm study accuracy``). Under construction in this session."""
from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add this study's command-line arguments to ``parser``."""


def main(args: argparse.Namespace) -> int:
    """Run the study from parsed arguments; return the exit code."""
    raise NotImplementedError("the accuracy study is being built")
