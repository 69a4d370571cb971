"""Simulation: scenarios and the batched sampled-data closed loop."""
