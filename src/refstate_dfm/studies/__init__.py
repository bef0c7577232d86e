"""Studies run from ``refstate-dfm study NAME``: what accuracy costs in time (``accuracy``) and
whether the hard cases stay numerically stable (``robustness``).

Each study module exposes ``add_arguments(parser)`` and ``main(args) -> int`` (the exit code).

The studies are a harness *above* the library: they use the model, the scene loader and the
solvers, and run configurations in subprocesses (``python -m refstate_dfm...``), but nothing in
the library imports them, and they do not import the command line (:mod:`refstate_dfm.cli`
imports them to register the ``study`` subcommands).
"""
from __future__ import annotations

from ..errors import InputError

__all__ = ["StudyError"]


class StudyError(InputError):
    """Bad study input (an unknown case or group, a doc page without its markers); the command
    line reports it on one line and exits with code 2."""
