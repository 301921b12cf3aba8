"""Reports from the results store: tidy per-run metrics, tables (CSV / Markdown / LaTeX / HTML) and plots,
and ``index.html``, the whole report on one offline page.

Everything here is computed from ``manifest.json``, ``returns.parquet`` and ``train_log.parquet`` only
(the store is the only contract between training and reporting); this package imports
``morlbench.results``, ``morlbench.metrics``, ``morlbench.stats``, numpy, pandas and matplotlib, never
torch, the core, the algorithms or the envs. The entry point is :func:`morlbench.reports.build.build_report`;
submodules are imported on demand so that ``import morlbench.reports`` stays cheap.
"""
