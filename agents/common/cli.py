"""Exit codes and one-line errors of the ``agents`` command lines.

``python -m agents.train`` / ``vivenv-train`` and ``python -m agents.evaluate``
/ ``vivenv-evaluate`` share one convention:

====  =====================================================================
exit  meaning
====  =====================================================================
0     success
1     the work failed (a runtime error: disk full, a diverging simulation
      that cannot be scored, a bug); one line ``prog: error: <Type>: ...``
2     usage error: an argument, a config entry or a file the command names
      is wrong; one line ``prog: error: ...`` naming it, quoting the value
      and saying what is allowed. Detected before any work or any write.
130   interrupted by SIGINT (143: SIGTERM); the line says what was saved
====  =====================================================================

``--debug`` adds the traceback. Each command has a ``run(argv)`` that
returns its result (a run directory, a report) and raises instead; ``main``
wraps it for the console scripts.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


class UsageError(ValueError):
    """A bad argument, config entry or input file: exit status 2."""


class Interrupted(RuntimeError):
    """Stopped by a signal after saving what could be saved; ``code`` is 128 + signal."""

    def __init__(self, message: str, signum: int = signal.SIGINT) -> None:
        super().__init__(message)
        self.code = 128 + int(signum)


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors raise ``UsageError`` (one line, no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(message)


def one_line(err: BaseException) -> str:
    """The exception's message on one line (its type name if it has none)."""
    text = " ".join(str(err).split())
    return text or type(err).__name__


def run_main(prog: str, run: Callable[[list[str]], Any], argv: Sequence[str] | None) -> int:
    """Call ``run(argv)`` and turn its outcome into an exit status and one stderr line."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args

    def report(line: str, code: int) -> int:
        if debug:
            traceback.print_exc()
        print(f"{prog}: {line}", file=sys.stderr)
        return code

    try:
        run(args)
    except UsageError as err:
        return report(f"error: {one_line(err)}", EXIT_USAGE)
    except Interrupted as err:
        return report(one_line(err), err.code)
    except KeyboardInterrupt:
        return report("interrupted", 128 + signal.SIGINT)
    except Exception as err:  # a runtime failure: one line, the traceback with --debug
        return report(f"error: {type(err).__name__}: {one_line(err)}", EXIT_FAILURE)
    return EXIT_OK


# ------------------------------------------------- argparse value types
def int_type(minimum: int | None = None, maximum: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` for an int within ``[minimum, maximum]`` (messages say the range)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an int, got {text!r}") from None
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {text!r}")
        if maximum is not None and value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum}, got {text!r}")
        return value

    parse.__name__ = "int"
    return parse


def float_type(minimum: float = -math.inf, maximum: float = math.inf) -> Callable[[str], float]:
    """An argparse ``type`` for a finite float within ``[minimum, maximum]``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum:g}, got {text!r}")
        if value > maximum:
            raise argparse.ArgumentTypeError(f"must be <= {maximum:g}, got {text!r}")
        return value

    parse.__name__ = "float"
    return parse


def checked(check: Callable[[str], Any]) -> Callable[[str], Any]:
    """An argparse ``type`` from a function raising ValueError/TypeError (e.g. ``parse_speeds``)."""

    def parse(text: str) -> Any:
        try:
            return check(text)
        except (TypeError, ValueError) as err:
            raise argparse.ArgumentTypeError(one_line(err)) from None

    parse.__name__ = getattr(check, "__name__", "value")
    return parse
