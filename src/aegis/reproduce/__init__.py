"""Every table and figure of the paper one command away: ``python -m aegis.reproduce``.

:mod:`~aegis.reproduce.targets` says which runs and evaluations each result needs and writes
its table (markdown + CSV, :mod:`~aegis.reproduce.stats`) or figure (PNG + SVG,
:mod:`~aegis.reproduce.figures`); :mod:`~aegis.reproduce.grid` executes them in worker
processes or on Ray; :mod:`~aegis.reproduce.report` gathers everything into one HTML page.
"""
