"""``python -m agents.evaluate`` / ``vivenv-evaluate``: compare absorbers
(``agents.evaluation.command``)."""

from .evaluation.command import main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
