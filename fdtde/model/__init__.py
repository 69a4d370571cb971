"""The EHA model: parameters and presets, plant, leakage fault, sensors."""
