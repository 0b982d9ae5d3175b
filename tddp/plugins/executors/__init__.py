"""Standard executors: ``local`` (a process pool), ``dask`` and ``ray``.

Importing this package registers the three; ``dask`` and ``ray`` import their libraries
only when they run something.
"""

from tddp.plugins.executors import dask, local, ray  # noqa: F401
