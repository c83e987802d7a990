"""The ``ekflow`` command line.

Every error in what the user asked for is one line on stderr naming the field and the
allowed values (with a suggestion for a near miss of a name), with exit code 2, and nothing
is written; a campaign file with several errors gives one line for each. A file that cannot
be written (a full disk, a read-only folder) or a cluster that cannot be started is one line
too, exit 1; Ctrl-C is one line, exit 130.

Commands: ``study`` (:mod:`ekflow.cli.study`); ``scenes``, ``scene``, ``plot``, ``export``
(:mod:`ekflow.cli.scenes`); ``run``, ``validate``, ``status``, ``collect``, ``report``
(:mod:`ekflow.cli.campaigns`). argparse parses them: it gives ``--help``, usage lines and
typed options; its own errors are made one line, with a suggestion for a mistyped command.
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys
from typing import NoReturn, Sequence

from ekflow.cli.common import EXIT_DIVERGED, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_USAGE, UsageError, os_error
from solver.registry import did_you_mean

__all__ = ["EXIT_DIVERGED", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_USAGE", "UsageError", "build_parser", "entry", "main"]

_INVALID_CHOICE = re.compile(r"invalid choice: '(?P<given>[^']*)' \(choose from (?P<choices>.*)\)")


class _OneLineErrorParser(argparse.ArgumentParser):
    """argparse's own errors in one line, like every other error of the command."""

    def error(self, message: str) -> None:  # type: ignore[override]
        found = _INVALID_CHOICE.search(message)
        if found:
            choices = re.findall(r"'([^']*)'", found.group("choices"))
            hint = did_you_mean(found.group("given"), choices)
            message = f"{message[: found.start()]}unknown command {found.group('given')!r}{hint}; allowed: {', '.join(choices)}"
        self.exit(EXIT_USAGE, f"ekflow: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``ekflow`` command."""
    from ekflow.cli import campaigns, scenes, study

    parser = _OneLineErrorParser(prog="ekflow", description="Electrokinetic flow studies with implicit SPH.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_OneLineErrorParser)
    study.add_parsers(commands)
    scenes.add_parsers(commands)
    campaigns.add_parsers(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ekflow`` console script."""
    given = list(sys.argv[1:] if argv is None else argv)
    try:
        if given[:1] == ["run"]:
            # first of all: the local workers' imports then go on meanwhile, on another core, while
            # this process imports the parser's and the campaign's modules (ekflow.campaigns.forkserver)
            from ekflow.campaigns.forkserver import start_forkserver

            start_forkserver()
        parser = build_parser()
        arguments = parser.parse_args(argv)
    except SystemExit as stop:  # --help, or a usage error already reported in one line
        return stop.code if isinstance(stop.code, int) else EXIT_USAGE
    except KeyboardInterrupt:  # Ctrl-C while the command's modules load
        print("ekflow: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    arguments.argv = given
    try:
        return arguments.handler(arguments)
    except (UsageError, ValueError) as error:
        for line in str(error).splitlines() or [type(error).__name__]:
            print(f"ekflow: error: {line}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:
        print(f"ekflow: error: {os_error(error, 'a file')}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("ekflow: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED



def entry() -> NoReturn:
    """The ``ekflow`` console script: :func:`main`, then the process ends without the interpreter's teardown.

    When :func:`main` returns, what the command wrote is complete (every file is written
    atomically and flushed, a campaign's cluster is closed); the teardown would only free,
    one by one, the objects of numba, LLVM, xarray and dask, about 1 s after a campaign. A
    forkserver ``ekflow run`` started is stopped first (:mod:`ekflow.campaigns.forkserver`).
    """
    code = main()
    from ekflow.campaigns.forkserver import stop_forkserver

    stop_forkserver()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe (``| head``): nothing left to say there
            pass
    os._exit(code)

