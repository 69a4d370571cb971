"""Healthy logs as records for fitting, read again for every pass a fit needs: calibration in bounded memory.

A detector's fit, the envelope and the threshold read the healthy records through
:class:`fdtde.detect.records.HealthyRecords`, as many times as they ask. A log read chunk by chunk
(:func:`fdtde.io.reader.open_log`) is one :class:`HealthyLog`: its residual is kept in memory when
the log is short enough (:data:`fdtde.detect.records.KEEP_SAMPLES`), else written on its first pass
to a temporary file and read back from there on the later ones (:class:`fdtde._util.spill.Spill`;
computed again only where the spill gave up). Every fit gives the same result however the records
are cut (tests/test_calibrate_chunks.py).
"""

from __future__ import annotations

from dataclasses import fields
from typing import TYPE_CHECKING, Any
from collections.abc import Iterator

import numpy as np

from fdtde._util.spill import Spill
from fdtde.detect.conditions import ConditionedResidual, ConditionState
from fdtde.detect import records

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.io.run import Run
    from fdtde.estimation.lumped_tde import ResidualEstimator
    from fdtde.estimation.residual import Residual
    from fdtde.io.chunks import LogChunks
    from fdtde.model.params import Preset


class HealthyLog:
    """The residual of one log, chunk by chunk, computed afresh on every pass (or kept when short).

    Parameters
    ----------
    log : LogChunks
        The log.
    model : Preset
        The model.
    estimator : ResidualEstimator
        SOED and ψ3 settings.
    path : str, optional
        Named in errors.
    """

    def __init__(
        self, log: "LogChunks", model: "Preset", estimator: "ResidualEstimator", *, path: str | None = None
    ) -> None:
        self.log, self.model, self.estimator, self.path = log, model, estimator, path
        self.samples: int | None = None
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.passes = 0
        self._kept: list | None = None
        self._raw: list | None = None
        self._spill: Spill | None = None

    @property
    def shareable(self) -> bool:
        """Whether forked workers may read it at once: kept in memory, or spilled (read at explicit
        offsets); a log read again from its file is not (the workers would share the file's offset)."""
        return self._kept is not None or self._spill is not None

    def raw(self) -> "LogChunks":
        """The log's samples, as chunks: those kept from the last pass when short, else read again.

        Returns
        -------
        LogChunks
        """
        from dataclasses import replace

        if self._raw is not None:
            kept = self._raw
            return replace(self.log, streamed=False, _chunks=lambda: iter(kept), _between=None)
        if self._spill is not None:  # the samples spilled beside the residual: not decoded again
            spill = self._spill

            def chunks() -> Iterator[Run]:
                return (_unpack_raw(a, r) for a, r in spill.read("raw."))

            return replace(self.log, streamed=False, _chunks=chunks, _between=None)
        return self.log

    def __iter__(self) -> Iterator["Residual"]:
        if self._kept is not None:
            yield from self._kept
            return
        if self._spill is not None:
            for arrays, rest in self._spill.read("res."):
                yield _unpack(arrays, rest)
            return
        from fdtde.estimation.residual import ResidualStream

        self.passes += 1
        rs, cond = ResidualStream(self.model, self.estimator, path=self.path), ConditionState()
        kept: list | None = []
        raw: list = []
        spill: Spill | None = None
        n = 0
        done = False
        t_first: float | None = None
        t_last: float | None = None
        try:
            for chunk in self.log:
                res = ConditionedResidual.of(rs.push(chunk), cond)
                if res.time.size and t_first is None:
                    t_first = float(res.time[0])
                if res.time.size:
                    t_last = float(res.time[-1])
                n += res.time.size
                if kept is not None and n > records.KEEP_SAMPLES:  # too long to keep: spill it instead
                    spill = Spill()
                    for r, c in zip(kept, raw):
                        spill.add(*_pack(r, c))
                    kept, raw = None, []
                if kept is not None:
                    kept.append(res)
                    raw.append(chunk)
                elif spill is not None and spill.ok:
                    spill.add(*_pack(res, chunk))
                yield res
            done = True
        finally:
            if not done and spill is not None:  # a pass left before its end: its spill is incomplete
                spill.drop()
        # a complete pass says where the log starts and ends (one left early, e.g. for a first chunk, does not)
        self.samples, self.t_first, self.t_last = n, t_first, t_last
        self._kept = kept
        self._raw = raw if kept is not None else None
        self._spill = spill if spill is not None and spill.ok else None
        if self._spill is not None:
            self._spill.flush()


def _pack(res: ConditionedResidual, chunk: Any) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A chunk's residual arrays (``res.<field>``, ``res.cond.<name>``) and samples (``raw.time``,
    ``raw.<signal>``), and the rest of both (settings, metadata, None)."""
    arrays: dict[str, np.ndarray] = {"raw.time": chunk.time}
    arrays.update({f"raw.{k}": v for k, v in chunk.signals.items()})
    rest: dict[str, Any] = {}
    for f in fields(res):
        v = getattr(res, f.name)
        if isinstance(v, np.ndarray):
            arrays[f"res.{f.name}"] = v
        elif f.name == "cond":
            arrays.update({f"res.cond.{k}": c for k, c in v.items()})
        else:
            rest[f.name] = v
    raw = {f.name: getattr(chunk, f.name) for f in fields(chunk) if f.name not in ("time", "signals")}
    return arrays, {"res": rest, "raw": raw}


def _unpack(arrays: dict[str, np.ndarray], rest: dict[str, Any]) -> ConditionedResidual:
    cond = {k[9:]: v for k, v in arrays.items() if k.startswith("res.cond.")}
    own: dict[str, Any] = {k[4:]: v for k, v in arrays.items() if not k.startswith("res.cond.")}
    return ConditionedResidual(**own, **rest["res"], cond=cond)


def _unpack_raw(arrays: dict[str, np.ndarray], rest: dict[str, Any]) -> Run:
    from fdtde.io.run import Run

    signals = {k[4:]: v for k, v in arrays.items() if k != "raw.time"}
    return Run(time=arrays["raw.time"], signals=signals, **rest["raw"])
