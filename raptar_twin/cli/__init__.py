"""``raptar-twin`` command line: parses arguments, calls the library, prints, maps exit codes.

Exit codes: 0 ok, 2 bad input, 3 robot/instrument fault, 4 a regression band violated (``check``),
5 the environment failed (a full or failing disk), 130 / 143 stopped by SIGINT / SIGTERM, 1
anything else. Bad input is one line
on stderr, ``error: <file>: <field.path>: <problem>``, never a traceback. Results go to stdout
(``--json``: one JSON object as the last line); progress and notes go to stderr. Every command
takes ``-v`` / ``--log-level LEVEL`` and ``--log-file FILE``: the library's log (the campaign's
steps at INFO, the analyzer's SCPI exchange at DEBUG) goes to the file, or to stderr (WARNING
by default, so normal output stays clean).

The commands live in :mod:`~raptar_twin.cli.campaign_commands`,
:mod:`~raptar_twin.cli.study_commands` and :mod:`~raptar_twin.cli.tool_commands`, the parser in
:mod:`~raptar_twin.cli.parser`; :func:`main` runs one command and maps what it raises to an exit
code. Nothing in the library imports this package.
"""

from __future__ import annotations

import logging
import signal
import sys
from collections.abc import Sequence

from raptar_twin.campaign.stop_request import Terminated
from raptar_twin.cli.log_setup import library_logging
from raptar_twin.cli.parser import build_parser
from raptar_twin.cli.stop_signals import interrupted, raise_terminated
from raptar_twin.cli.tool_commands import cmd_serve_analyzer
from raptar_twin.errors import (
    InstrumentError,
    RaptarError,
    RobotFault,
    ScenarioError,
    StorageError,
)
from raptar_twin.exit_codes import (
    EXIT_BAD_INPUT,
    EXIT_ENVIRONMENT,
    EXIT_FAULT,
    EXIT_OTHER,
    EXIT_SIGINT,
    EXIT_SIGTERM,
)
from raptar_twin.files import STORAGE_ERRNOS

__all__ = ["build_parser", "cmd_serve_analyzer", "main"]
log = logging.getLogger(__name__)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.command_line = list(sys.argv[1:] if argv is None else map(str, argv))
    try:
        signal.signal(signal.SIGTERM, raise_terminated)
    except ValueError:  # not the main thread (an embedding application): leave SIGTERM alone
        pass
    try:
        with library_logging(args):
            code = args.func(args)
            log.info("exit code %d", code)
            return code
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (RobotFault, InstrumentError) as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAULT
    except StorageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_ENVIRONMENT
    except RaptarError as exc:
        print(f"error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_OTHER
    except OSError as exc:  # e.g. a read-only or full run directory: input the tool cannot use
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"error: {where}{exc.strerror or exc}", file=sys.stderr)
        # A full or failing disk is the machine's failure, not the input's.
        return EXIT_ENVIRONMENT if exc.errno in STORAGE_ERRNOS else EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return interrupted(args, "SIGINT", EXIT_SIGINT)
    except Terminated:
        return interrupted(args, "SIGTERM", EXIT_SIGTERM)
