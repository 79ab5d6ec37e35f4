"""``python -m stratopt`` is the same as the ``stratopt`` console script."""

from stratopt.cli import main

raise SystemExit(main())
