"""Shared fixtures: simulated runs (cached per session) and their logs."""

from __future__ import annotations

import dataclasses

import pytest

import fdtde

fdtde.configure_jit_cache()  # what the command does; importing fdtde no longer does it

from fdtde.io.mcap.writer import write_run
from fdtde.model.presets import load_preset
from fdtde.sim.scenarios import make_scenario
from fdtde.sim.simulate import simulate


@pytest.fixture(scope="session")
def paper():
    return load_preset("paper")


@pytest.fixture(scope="session")
def noise_free(paper):
    """The paper preset with ideal sensors (no quantization, no pressure noise)."""
    return dataclasses.replace(
        paper, sensors=dataclasses.replace(paper.sensors, position_quantum=0.0, pressure_noise_std=0.0)
    )


@pytest.fixture(scope="session")
def healthy_batch(paper):
    return simulate(paper, make_scenario("healthy"), seeds=[11, 12])


@pytest.fixture(scope="session")
def leak_batch(paper):
    return simulate(paper, make_scenario("leak-abrupt"), seeds=[11])


@pytest.fixture(scope="session")
def log_dir(tmp_path_factory, paper):
    """Logs written once: two healthy calibration seeds, an unseen healthy seed, leaks."""
    d = tmp_path_factory.mktemp("logs")
    runs = [
        ("h1", "healthy", None, 1),
        ("h2", "healthy", None, 2),
        ("h3", "healthy", None, 3),
        ("leak5", "leak-abrupt", 5e-8, 4),
        ("leak25", "leak-abrupt", 2.5e-8, 4),
    ]
    batch = simulate(paper, [make_scenario(s, ct0=c) for _, s, c, _ in runs], seeds=[seed for *_, seed in runs])
    for i, (name, *_r) in enumerate(runs):
        write_run(batch.run(i), d / f"{name}.mcap")
    return d
