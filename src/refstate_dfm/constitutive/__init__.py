"""The constitutive layer: every law of the paper, written around the reference state X0.

Importing the package registers the built-in laws (:mod:`.laws`): fracture (2a)–(2d) and
Barton–Bandis, matrix (3a)–(3d), fluid (3e) and the mobility; contact functions are in
:mod:`.contact`.
"""
from . import fluid, fracture, matrix, thermal  # noqa: F401  (register the built-in laws)
from .laws import (
                   QUANTITIES,
                   Law,
                   LawCheck,
                   LawCheckError,
                   LawError,
                   LawSet,
                   check_law,
                   get_law,
                   law_names,
                   laws,
                   register_law,
                   unregister_law,
)

__all__ = ["QUANTITIES", "Law", "LawCheck", "LawCheckError", "LawError", "LawSet", "check_law", "get_law",
           "law_names", "laws", "register_law", "unregister_law"]
