"""``signalsight compare``: every controller on every scenario over many seeds, fairly tuned.

* :mod:`.scenarios` — what to run on: the paper's groups, the four-arm junction, TOML files;
* :mod:`.tasks` — one run as a keyed task, its result row, the store that makes a sweep resume;
* :mod:`.tuning` — the stated grids the baselines are tuned over, on tuning seeds;
* :mod:`.engine` — where runs go: Dask distributed (a local cluster or ``--address``), or serial;
* :mod:`.stats` — bootstrap confidence intervals, paired sign-flip tests, Holm's correction;
* :mod:`.report` — the comparison rows, table and figure.
"""
