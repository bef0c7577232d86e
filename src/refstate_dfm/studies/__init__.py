"""Studies run from ``refstate-dfm study NAME``: what accuracy costs in time (``accuracy``) and
whether the hard cases stay numerically stable (``robustness``).

Each study module exposes ``add_arguments(parser)`` and ``main(args) -> int`` (the exit code).
"""
