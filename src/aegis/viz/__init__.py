"""Overlays, frames and videos a person can look at."""
