"""The calibration's temporary file (fdtde._util.spill): bit for bit back, and never on a RAM disk unasked."""

from __future__ import annotations

import numpy as np

from fdtde._util import spill


def test_chunks_come_back_bit_for_bit_in_order():
    rng = np.random.default_rng(0)
    chunks = [
        {"t": np.arange(n, dtype=float), "x": rng.standard_normal((n, 3)), "b": rng.random(n) > 0.5}
        for n in (5, 0, 1000)
    ]
    s = spill.Spill(budget=1 << 20)
    for i, c in enumerate(chunks):
        assert s.add(c, {"i": i})
    back = list(s)
    assert [r for _, r in back] == [{"i": 0}, {"i": 1}, {"i": 2}]
    for c, (a, _) in zip(chunks, back):
        for k in c:
            assert a[k].dtype == c[k].dtype and a[k].shape == c[k].shape
            np.testing.assert_array_equal(a[k], c[k])
    assert list(s) and len(s) == 3  # read again: the same
    s.drop()
    assert not s.ok and list(s) == []


def test_past_its_budget_a_spill_gives_up_and_holds_nothing():
    s = spill.Spill(budget=1000)
    assert s.add({"x": np.zeros(100)})  # 800 bytes
    assert not s.add({"x": np.zeros(100)})
    assert not s.ok and len(s) == 0 and list(s) == []


def test_a_temporary_folder_in_memory_is_not_spilled_to(tmp_path, monkeypatch):
    mounts = tmp_path / "mounts"
    mounts.write_text(
        "/dev/vda1 / ext4 rw 0 0\ntmpfs /tmp tmpfs rw,nosuid 0 0\n/dev/vdb1 /tmp/big\\040disk xfs rw 0 0\n"
    )
    assert spill.in_memory("/tmp", str(mounts))
    assert spill.in_memory("/tmp/x/y", str(mounts))
    assert not spill.in_memory("/tmp/big disk/run", str(mounts))  # a disk mounted inside it
    assert not spill.in_memory("/var/tmp", str(mounts))
    assert not spill.in_memory("/tmp", str(tmp_path / "absent"))
    monkeypatch.setattr(spill, "in_memory", lambda folder: True)
    monkeypatch.delenv("FDTDE_SPILL_BYTES", raising=False)
    assert spill.spill_budget() == 0
    monkeypatch.setenv("FDTDE_SPILL_BYTES", "1e6")  # asked for: spilled, within the free space
    assert 0 < spill.spill_budget() <= 1_000_000
