"""One error hierarchy for the library (DESIGN §6).

::

    RefstateError                      every error the library raises on purpose
    ├── InputError (ValueError)        bad input: scene, data, geometry, boundary conditions,
    │                                  ill-posed setups; the command line exits with code 2
    └── NumericalError (RuntimeError)  a solver failed on well-formed input (Newton, linear
                                       solves, time stepping); the command line exits with code 1

The stage modules keep their own, more specific classes (``SceneError``, ``NetworkError``,
``NewtonError``, ...) below these two. Some also keep an extra built-in base they had before
the hierarchy existed (``DataError`` and ``MeshError`` are also ``RuntimeError`` subclasses),
so existing ``except`` clauses go on working. This module imports nothing from the package,
so every layer can use it.
"""
from __future__ import annotations

__all__ = ["RefstateError", "InputError", "NumericalError"]


class RefstateError(Exception):
    """Base class of the errors raised by refstate_dfm."""


class InputError(RefstateError, ValueError):
    """The input is wrong: scene, data files, geometry, boundary conditions, an ill-posed setup.

    The message names the offending key or item; fixing the input fixes the error."""


class NumericalError(RefstateError, RuntimeError):
    """A numerical method failed on input that was accepted (Newton, linear solver, time
    stepping); the message says how and where."""
