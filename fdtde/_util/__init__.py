"""Shared utilities: errors and exit codes, atomic writes, TOML reading, the JIT cache, shipped data.

This package imports nothing else of fdtde, so every other package may use it.
"""
