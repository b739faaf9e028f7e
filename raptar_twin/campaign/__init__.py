"""A measurement campaign end to end: the run directory and its journal, the scan controller
(typed only against the backend protocols), the orchestration (``run_campaign``, ``open_run``),
the dry-run plan, progress observers, the rerun recording and the lab-day preflight."""
