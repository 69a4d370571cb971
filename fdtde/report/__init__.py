"""Figures and report writers."""
