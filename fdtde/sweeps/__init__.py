"""Detection-performance sweeps over fault evolution rate α and leakage size C_t0."""
