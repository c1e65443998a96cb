"""Every table and figure of the paper one command away: ``python -m aegis.reproduce``.

:mod:`~aegis.reproduce.targets` names each result and the evaluations it needs
(:mod:`~aegis.reproduce.budget`: budgets and the shared run sets);
:mod:`~aegis.reproduce.grid` executes runs and evaluations in worker processes or on Ray;
:mod:`~aegis.reproduce.analyses` writes the tables (markdown + CSV,
:mod:`~aegis.reproduce.stats`) and figures (PNG + SVG, :mod:`~aegis.reproduce.figures`,
:mod:`~aegis.reproduce.curves`); :mod:`~aegis.reproduce.report` gathers them into one HTML page.
"""
