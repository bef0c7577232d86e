"""``python -m refstate_dfm`` runs the ``refstate-dfm`` command line."""
from .cli import main

raise SystemExit(main())
