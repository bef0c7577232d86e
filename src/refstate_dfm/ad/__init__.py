"""Eager forward-mode AD: values with per-variable Jacobian blocks (METHODS §4.2)."""
from .array import AdArray, Diag, concatenate, variable
from .check import assert_jacobian, assert_system_jacobian, fd_jacobian

__all__ = ["AdArray", "Diag", "concatenate", "variable", "assert_jacobian", "assert_system_jacobian", "fd_jacobian"]
