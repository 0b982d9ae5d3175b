"""Standard executors: ``local`` (a process pool), ``dask`` and ``ray``.

`tddp.plugins` registers the three by name, each module imported on first use; ``dask``
and ``ray`` import their libraries only when they run something.
"""
