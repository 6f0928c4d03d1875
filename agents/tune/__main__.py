"""``python -m agents.tune``."""

from .command import main

raise SystemExit(main())
