"""Runs on disk: output directories and checkpoints."""
