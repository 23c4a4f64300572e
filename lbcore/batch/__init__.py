"""Many surfaces at once: sweeps and cohorts on Dask, and what to make of them.

Sweeps and cohorts run on a Dask cluster, their results table, the distance matrix
of a batch and the keratoconus-detection experiment.

:mod:`.spec` reads sweep specifications, :mod:`.tasks` analyses one surface and makes
its row, :mod:`.runner` runs many on a Dask cluster (local or remote) and writes each
result as it arrives, :mod:`.table` reads and writes the results table, :mod:`.distances`
builds the shape-DNA distance matrix and its embedding, :mod:`.cohort` synthesises
normal and keratoconic corneas and measures how well distances separate them.
"""
