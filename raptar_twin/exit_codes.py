"""The process exit codes of ``raptar-twin``: the one home of the numbers a lab's CI reads.

The CLI returns them and provenance records them in ``meta.json`` (a session's ``exit``), so a
run's recorded exit and the process's exit code are the same number by construction.
"""

from __future__ import annotations

import signal

EXIT_OK = 0
EXIT_OTHER = 1  # an error that is neither bad input nor a fault (no point measured, a bug)
EXIT_BAD_INPUT = 2
EXIT_FAULT = 3
EXIT_BANDS = 4  # `check`: a regression band or baseline not met
EXIT_ENVIRONMENT = 5  # the machine failed (disk full, an I/O error), not the input: free space, resume
EXIT_SIGINT = 128 + signal.SIGINT  # 130, as a shell reports a Ctrl-C
EXIT_SIGTERM = 128 + signal.SIGTERM  # 143
