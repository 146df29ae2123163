"""Logs of a control loop: CSV and MCAP, read and write (:mod:`mpic.logs.log`), and the figures of
a log (:mod:`mpic.logs.figures`, the ``plots`` extra)."""
from mpic.logs.log import COLUMNS, SimLog, columns, log_format, read_csv, read_log, read_mcap  # noqa: F401
