"""The ``bayeshead`` command line.

Exit codes: 0 success, 1 runtime error (bad file, failed computation),
2 usage error (bad option). Errors are one line on stderr; ``--debug`` shows
the traceback.
"""
from __future__ import annotations

import argparse
import sys
import warnings

from bayeshead._errors import BayesheadError


def _format_warning(message, category, filename, lineno, file=None, line=None):
    return f"bayeshead: warning: {message}\n"


def build_parser() -> argparse.ArgumentParser:
    from bayeshead import __version__
    from bayeshead.cli import commands

    parser = argparse.ArgumentParser(
        prog="bayeshead",
        description="Speech-driven, emotion-dependent rigid head motion with a Bayesian layer.",
    )
    parser.add_argument("--version", action="version", version=f"bayeshead {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    commands.register(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the console script. Returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = warnings.formatwarning  # restored below: main() may be called in-process (tests, notebooks)
    warnings.formatwarning = _format_warning
    try:
        result = args.func(args)
        return int(result or 0)
    except BayesheadError as exc:
        if args.debug:
            raise
        print(f"bayeshead: error: {exc}", file=sys.stderr)
        return 1
    except (OSError, MemoryError) as exc:
        if args.debug:
            raise
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        reason = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        print(f"bayeshead: error: {where}{reason}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bayeshead: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.formatwarning = previous


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
