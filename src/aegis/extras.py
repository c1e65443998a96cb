"""Optional extras: which one a missing module comes with, in one line.

``pip install -e .`` installs what training and evaluation need; ``repro`` (statistics,
figures, the Ray engine), ``dev`` (tests, ruff) and ``peers`` (highway-env) are extras.
"""

from __future__ import annotations

import importlib.util

# what `python -m aegis.reproduce` imports, by the extra that installs it
REPRO_MODULES = ("matplotlib", "scipy", "rliable", "pandas", "imageio")


class MissingExtra(RuntimeError):
    """An optional dependency is not installed; the message names the extra to install."""

    def __init__(self, extra: str, what: str) -> None:
        super().__init__(f"{what}: install the {extra!r} extra: pip install -e '.[{extra}]'")
        self.extra = extra


def missing(modules: tuple[str, ...]) -> list[str]:
    """The ``modules`` that cannot be imported here (not installed)."""
    return [m for m in modules if importlib.util.find_spec(m) is None]
