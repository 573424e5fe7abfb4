"""Reading and writing session logs.

The one entry point is :func:`open_log` (any supported log → :class:`SessionLog`,
aligned on the controller's grid with a quality report). The modules, in the order
data flows:

* :mod:`~exolog.io.opcode`, :mod:`~exolog.io.reader` — the MCAP record walker;
* :mod:`~exolog.io.decoder` — the decoder protocol; :mod:`~exolog.io.v1` (log format
  v1's JSON), :mod:`~exolog.io.ros2` (ROS 2 CDR and ROS-style JSON),
  :mod:`~exolog.io.tdms`, :mod:`~exolog.io.text` (CSV, LVM) read files, the last
  three through a :mod:`~exolog.io.mapping`;
* :mod:`~exolog.io.align` — the grid, alignment and data quality, into a
  :class:`~exolog.io.session.SessionLog` (:mod:`~exolog.io.session`);
* :mod:`~exolog.io.logs` — :func:`open_log`, :func:`decode_log`, ``info``;
* :mod:`~exolog.io.writer`, :mod:`~exolog.io.convert` — v1 logs, CSV/Parquet and
  re-simulations out.
"""

from .align import session_from_topics
from .session import SessionLog, TopicQuality
from .decoded import DecodedLog
from .logs import decode_log, describe_log, describe_session, format_info, open_log
from .v1 import read_log

__all__ = ["DecodedLog", "SessionLog", "TopicQuality", "decode_log", "describe_log",
           "describe_session", "format_info", "open_log", "read_log", "session_from_topics"]
