"""Fleet replay: ``tireforce batch``, many drive logs as Dask tasks into a Parquet dataset.

Needs the optional extra ``tireforce[fleet]`` (dask[distributed], pyarrow); nothing outside
this package imports it, and this module imports nothing.

Modules: :mod:`.manifest` (the work: a CSV or YAML manifest, or a directory with a mapping of
sub-directories to configurations, into :class:`~.manifest.Job`), :mod:`.fingerprint` (the
hashes of inputs, configurations and the code that decide what is re-run), :mod:`.schema`
(the dataset's and the summary's Arrow schemas), :mod:`.task` (one log on a worker: replay,
Parquet file, summary row), :mod:`.summary` (the summary table and the resume decisions),
:mod:`.batch` (the client side: cluster, tasks, progress, signals).
"""
