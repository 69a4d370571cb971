"""A warning once per cause per command: the same simulation warning is not said once per run."""

from __future__ import annotations

import logging

from fdtde._util.logonce import ONCE, OncePerCause


def test_a_cause_is_said_once_and_another_cause_still_is(caplog):
    log = logging.getLogger("fdtde.test.once")
    f = OncePerCause()
    log.addFilter(f)
    try:
        with caplog.at_level(logging.WARNING, logger="fdtde.test.once"):
            for jerk in (9.25, 9.25, 3.1):  # one cause, three runs (the numbers differ, the cause does not)
                log.warning("the reference's jerk reaches %.3g m/s^3", jerk)
            log.warning("another cause")
        assert caplog.messages == ["the reference's jerk reaches 9.25 m/s^3", "another cause"]
        f.reset()
        with caplog.at_level(logging.WARNING, logger="fdtde.test.once"):
            log.warning("the reference's jerk reaches %.3g m/s^3", 1.0)
        assert caplog.messages[-1] == "the reference's jerk reaches 1 m/s^3"
    finally:
        log.removeFilter(f)


def test_three_controllers_on_one_reference_warn_once(caplog):
    """``fdtde replay`` runs three controllers on the same reference: one jerk warning, not three."""
    import fdtde

    ONCE.reset()
    with caplog.at_level(logging.WARNING, logger="fdtde.sim.simulate"):
        for controller in ("pid", "bctde", "ftc"):
            fdtde.simulate(
                duration_s=2.0,
                controller=controller,
                seed=1,
                estimator={"lipschitz": 1e-3},  # below the sine reference's jerk: the warning's cause
            )
    said = [m for m in caplog.messages if "Lipschitz" in m]
    assert len(said) == 1
