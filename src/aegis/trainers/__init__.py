"""Trainers (``python -m aegis.trainers.td3`` / ``.ppo``) and their factories."""

from __future__ import annotations
