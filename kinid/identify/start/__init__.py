"""The initial guess: functional lines, the calibration start, restarts, exploration."""
