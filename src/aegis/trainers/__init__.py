"""Trainers (``python -m aegis.trainers.td3`` / ``.ppo``) and their factories."""
