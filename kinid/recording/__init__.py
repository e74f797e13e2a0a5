"""Recordings of tracked poses: the recording type and its file formats."""
