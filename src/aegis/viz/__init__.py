"""Overlays, frames and videos a person can look at."""

from __future__ import annotations
