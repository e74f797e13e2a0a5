"""Runs on disk: output directories and checkpoints.

``layout`` names a run directory's files, ``outputs`` writes a finished run, ``checkpoint`` saves
and resumes an unfinished one (the run state it declares packed by ``state``, what started the
run read by ``inputs``).
"""
