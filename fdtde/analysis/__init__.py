"""Workflows over logs and simulations: identification, replay through other controllers, sweeps."""
