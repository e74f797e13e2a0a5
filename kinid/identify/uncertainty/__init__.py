"""What the data determine: standard errors, verdicts, the gauge-free joint geometry."""
