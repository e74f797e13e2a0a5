"""Canonical gauges: one model among the many that fit equally, the calibration's too."""
