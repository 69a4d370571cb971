"""Experiment design: the identification excitation (``excite``) and the experiment that separates two
faults that look alike on a model (``separation``)."""
