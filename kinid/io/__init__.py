"""Readers and writers of model files (URDF, MJCF)."""
