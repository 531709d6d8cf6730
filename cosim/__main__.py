"""``python -m cosim``: the same as the ``cosim`` console script."""

from .cli import main

raise SystemExit(main())
