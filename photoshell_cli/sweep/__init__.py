"""Parameter sweeps: one base case expanded into members, each run into its own folder.

* :mod:`.spec` reads and validates a sweep file (or a case plus ``--param``)
  and expands it into :class:`~.spec.Member` s, each with its fully
  validated case; it also picks subsets (``--index``, ``--shard``);
* :mod:`.member` runs one member (the same function for every executor):
  skip it if complete, resume it if interrupted, report it if it fails;
* :mod:`.executors` runs members in this process, in a local process pool,
  or as tasks of a Dask cluster;
* :mod:`.collect` gathers the members' summaries into one table.

The format of sweep files is documented in ``docs/guide/sweeps.md``; running on a
cluster in ``docs/guide/cluster.md``. Importing this package imports nothing heavy.
"""
