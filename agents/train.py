"""``python -m agents.train`` / ``vivenv-train``: train a policy (``agents.training.command``)."""

from .training.command import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
