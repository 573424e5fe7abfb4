"""Applications of the API over many sessions: the batch and the fleet.

* :mod:`exolog.app.batch`: one row per session (its analyses through
  :mod:`exolog.api`), run on Dask, and the table of rows;
* :mod:`exolog.app.fleet`: ``exolog batch``'s run, from the logs found to the
  table, ``fleet.json`` and the page (drawn by :mod:`exolog.report.fleet`, passed in).
"""
