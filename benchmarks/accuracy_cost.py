"""What accuracy costs in time (issue 8): a thin wrapper over ``refstate-dfm study accuracy``.

    python benchmarks/accuracy_cost.py --docs          # Salt Cove + verification cases -> docs/
    python benchmarks/accuracy_cost.py SCENE [--out DIR] [--fresh] [--list] [--groups ...]

Same arguments as ``refstate-dfm study accuracy`` (see ``--help``); resumable (runs are cached),
prints its total time. Absolute times depend on the machine; read the ratios. Not a test.
"""
from __future__ import annotations

import sys

from refstate_dfm.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["study", "accuracy", *sys.argv[1:]]))
