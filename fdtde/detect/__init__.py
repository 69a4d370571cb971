"""Detectors, alarm events and calibration of their thresholds."""
