"""Grids: the 2D matrix grid, its split mixed-dimensional form, fracture and interface grids."""
from .grid import Grid, GridError

__all__ = ["Grid", "GridError"]
