"""Many sessions of many devices: one row each, on Dask, and the fleet's trends.

* :mod:`.row`: one session's analyses (quality, identify, energy, autonomy) as one row;
* :mod:`.cluster`: running those as Dask tasks (in process, local cluster, or a
  scheduler's);
* :mod:`.table`: the ``sessions.parquet`` table;
* :mod:`.runner`: finding the logs, the incremental run, the fleet summary (its
  trends are :mod:`exolog.analysis.trends`);
* :mod:`.local`, :mod:`.processes`, :mod:`.worker`: the local workers.

:func:`exolog.app.fleet.run_fleet` runs ``exolog batch`` and writes its outputs.
"""
