"""Logs of other tools through a signal map, chunk by chunk: the same samples as a whole read, in bounded memory.

Every mapped log becomes a :class:`~fdtde.io.chunks.LogChunks` here: its raw series are fed
to a :class:`~fdtde.io.foreign.resample.Aligner` (the resampler's state carried from piece to piece)
and come out as uniform :class:`~fdtde.io.run.Run` chunks in SI, checked for plausibility as
they come. An MCAP file (a ROS 2 bag's storage, a Foxglove recording) is read in groups of its
chunks (:data:`GROUP_BYTES`): each group through the compiled fast path
(:func:`fdtde.io.foreign.fastmap.fast_series`) or, where that does not apply to the group, the
reference decoders, one message at a time; a rosbag2 directory with MCAP storage so, split after
split. CSV, MAT and TDMS files, SQLite bags and salvaged files are read whole and then aligned
the same way. :func:`fdtde.io.reader.load_log`
of a mapped log is this log read to its end, so the two cannot differ
(tests/test_mapped_chunks.py).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any
from collections.abc import Callable, Iterator

import numpy as np

from fdtde._util.errors import InputError
from fdtde.io.chunks import CHUNK_SAMPLES, LogChunks
from fdtde.io.mcap.index import mcap_index
from fdtde.io.report import LoadReport
from fdtde.io.foreign.resample import Aligner, plausibility
from fdtde.io.run import Run
from fdtde.io.foreign.signalmap import SignalMap

if TYPE_CHECKING:  # pragma: no cover
    from fdtde.model.params import Preset

#: compressed bytes of MCAP chunks read and decoded at a time
GROUP_BYTES = 16 << 20

Series = dict[str, tuple[np.ndarray, np.ndarray]]


def mapped_log(
    path: Path,
    smap: SignalMap,
    pieces: Callable[[], Iterator[Series]],
    *,
    model: Preset,
    repair: bool,
    report: LoadReport | None,
    source: str,
    samples: int = CHUNK_SAMPLES,
    streamed: bool = False,
    on_end: Callable[[float], None] | None = None,
) -> LogChunks:
    """A mapped log whose raw series come in pieces, as uniform chunks.

    Parameters
    ----------
    path : Path
        The log.
    smap : SignalMap
        Its map.
    pieces : callable
        Returns an iterator of raw series pieces (``{signal: (time, values)}``, scaled by the map).
    model : Preset
        The model: the plausibility checks and the residual's.
    repair : bool
        As :func:`~fdtde.io.foreign.resample.align`.
    report : LoadReport
        Completed with the ingest report when the log has been read to its end.
    source : str
        What the log is (``"mcap"``, ``"csv"``...), for the metadata.
    samples : int
        At most this many samples per chunk.
    streamed : bool
        The pieces are read from the file as they are needed.
    on_end : callable, optional
        Called with the last chunk's time when the log has been read (a salvage note).

    Returns
    -------
    LogChunks
    """
    meta: dict[str, Any] = {"source": f"{source} via map", "map": smap.path, "model": model.to_dict()}
    p = model.plant
    # the signals the map converts already (the pressures split from P_L follow P_L's scale)
    key = {"y": "y", "y_d": "y_d", "u": "u", "p1": "P1", "p2": "P2"}
    if smap.needs_pressure_split:
        key.update(p1="P_L", p2="P_L")
    scaled = {k for k, m in key.items() if m in smap.signals and smap.signals[m].scale != 1.0}

    def check(signals: dict[str, np.ndarray], *, small: bool) -> None:
        plausibility(
            signals,
            stroke=p.stroke,
            supply=p.P_s,
            u_max=p.u_max,
            path=str(path),
            small=small,
            scaled=scaled,
            preset=model.name,
        )

    def signals_of(sig: dict[str, np.ndarray], ingest: dict) -> dict[str, np.ndarray]:
        out = {"y": sig["y"], "y_d": sig["y_d"], "u": sig["u"]}
        out.update({k: v for k, v in sig.items() if k.startswith("aux_")})
        if not smap.needs_pressure_split:
            out["p1"], out["p2"] = sig["P1"], sig["P2"]
        else:
            from fdtde.model.sensors import chamber_pressures

            out["p1"], out["p2"] = chamber_pressures(np.asarray(sig["P_L"], dtype=float), p.P_s)
            ingest["pressures"] = "P1, P2 = (P_s ± P_L)/2 from the preset's P_s"
        return out

    def chunks() -> Iterator[Run]:
        al = Aligner(period=smap.time.period, repair=repair, path=str(path))
        ingest: dict[str, Any] = {}
        peaks: dict[str, float] = {}
        last = None

        def emit(t: np.ndarray, sig: dict[str, np.ndarray]) -> Iterator[Run]:
            nonlocal last
            if not t.size:
                return
            if "sample_period_s" not in meta:
                meta["sample_period_s"] = al.tau
                meta["ingest"] = ingest
            out = signals_of(sig, ingest)
            check(out, small=False)
            for k, v in out.items():
                peaks[k] = max(peaks.get(k, 0.0), float(np.max(np.abs(v))))
            for a in range(0, t.size, samples):
                last = t[min(t.size, a + samples) - 1]
                yield Run(
                    time=t[a : a + samples],
                    signals={k: v[a : a + samples] for k, v in out.items()},
                    metadata=meta,
                    report=report,
                )

        for piece in pieces():
            yield from emit(*al.push(piece))
        t, sig, rep = al.finish()
        ingest.update(rep)
        yield from emit(t, sig)
        # a pressure recorded in bar or MPa is tiny, not huge: judged on the whole log's peaks
        check({k: np.array([v]) for k, v in peaks.items()}, small=True)
        if report is not None:
            report.ingest = ingest
        if on_end is not None and last is not None:
            on_end(last)

    return LogChunks(path=path, metadata=meta, start_ns=0, report=report, streamed=streamed, _chunks=chunks)


def open_mapped(
    path: str | Path,
    smap: SignalMap,
    *,
    preset: Any = None,
    repair: bool = False,
    salvage: bool = False,
    report: LoadReport | None = None,
    samples: int = CHUNK_SAMPLES,
) -> LogChunks:
    """Any mapped log as chunks: an MCAP file group by group, anything else read whole first.

    Parameters
    ----------
    path : str or Path
        The log (a file, or a rosbag2 bag directory).
    smap : SignalMap
        Its map.
    preset : str or Preset, optional
        Model for the plausibility checks and the residual (default: the map's ``preset``, else ``paper``).
    repair, salvage : bool
        As :func:`~fdtde.io.reader.load_log`.
    report : LoadReport, optional
        The load report to complete (default a new one).
    samples : int
        At most this many samples per chunk.

    Returns
    -------
    LogChunks
    """
    from fdtde.io.foreign.sources import read_sources, sniff
    from fdtde.model.params import Preset
    from fdtde.model.presets import load_preset

    path = Path(path)
    report = report or LoadReport(path=str(path))
    report.map = smap.path
    model = preset if isinstance(preset, Preset) else load_preset(preset or smap.default_preset() or "paper")
    if not salvage and path.is_file() and sniff(path) == "mcap":
        log = open_mapped_mcap(path, smap, model=model, repair=repair, report=report, samples=samples)
        if log is not None:
            return log
    if not salvage and path.is_dir():
        log = _open_mcap_bag(path, smap, model=model, repair=repair, report=report, samples=samples)
        if log is not None:
            return log
    series, src = read_sources(path, smap, salvage=salvage)

    def salvaged(t_end: float) -> None:
        report.salvage = {"lossy": True, **src.lost, "recovered_until_s": float(t_end)}

    return mapped_log(
        path,
        smap,
        lambda: iter([series]),
        model=model,
        repair=repair,
        report=report,
        source=src.kind,
        samples=samples,
        on_end=salvaged if src.truncated else None,
    )


def open_mapped_mcap(
    path: Path, smap: SignalMap, *, model: Preset, repair: bool, report: LoadReport | None, samples: int = CHUNK_SAMPLES
) -> LogChunks | None:
    """An MCAP log of another tool read group by group of its chunks, or None when it cannot be.

    None (the caller reads it whole) for a file whose top-level records are not all chunks (an
    unchunked file) or that is cut off.

    Parameters
    ----------
    path : Path
        The file.
    smap : SignalMap
        Its map.
    model : Preset
        The model.
    repair : bool
        As :func:`~fdtde.io.foreign.resample.align`.
    report : LoadReport
        The load report.
    samples : int
        At most this many samples per chunk.

    Returns
    -------
    LogChunks or None
    """
    index = mcap_index(path)
    if index is None:
        return None
    return mapped_log(
        path,
        smap,
        lambda: _files([(path, index)], smap, path),
        model=model,
        repair=repair,
        report=report,
        source="mcap",
        samples=samples,
        streamed=True,
    )


def _open_mcap_bag(path: Path, smap: SignalMap, *, model, repair: bool, report, samples: int) -> LogChunks | None:
    """A rosbag2 bag with MCAP storage files, streamed file after file (None: read it whole)."""
    from fdtde.io.foreign.rosbag2 import bag_layout, check_topics

    layout = bag_layout(path)
    if layout["storage"] != "mcap" or layout["compression"] == "file":
        return None
    check_topics(path, layout, smap)
    files = layout["files"]
    indexes = [mcap_index(f) for f in files]
    if any(i is None for i in indexes):
        return None

    kind = f"rosbag2 (mcap, {len(files)} file{'s' if len(files) > 1 else ''})"
    return mapped_log(
        path,
        smap,
        lambda: _files(list(zip(files, indexes)), smap, path),
        model=model,
        repair=repair,
        report=report,
        source=kind,
        samples=samples,
        streamed=True,
    )


def _files(files: list, smap: SignalMap, path: Path) -> Iterator[Series]:
    """The pieces of MCAP files one after the other, then a check that every signal got a sample."""
    counts = dict.fromkeys(smap.signals, 0)
    channels: dict = {}
    from functools import partial

    from fdtde.io.mcap.streamed import read_ahead

    for f, index in files:
        # a group read, inflated and gathered on a thread while the one before is resampled and used
        for piece in read_ahead(partial(_pieces, f, index, smap, channels)):
            for k, (t, _) in piece.items():
                counts[k] += t.size
            yield piece
    missing = sorted({str(smap.signals[k].topic) for k, n in counts.items() if n == 0})
    if missing:
        topics = sorted({topic for _, topic, _ in channels.values()})
        raise InputError(
            f"no message on topic(s) {', '.join(missing)} (topics in the file: {', '.join(topics) or 'none'})",
            path=path,
        )


def _pieces(path: Path, index, smap: SignalMap, channels: dict) -> Iterator[Series]:
    """Raw series of each group of ``path``'s chunks; the channels it defines are added to ``channels``."""
    from fdtde.io.foreign.fastmap import fast_series, message_records

    known = (dict(index.schemas), dict(index.channels))
    groups, cur, size = [], [], 0
    for c in index.chunks:
        cur.append(c)
        size += c[1]
        if size >= GROUP_BYTES:
            groups.append(cur)
            cur, size = [], 0
    if cur:
        groups.append(cur)
    with path.open("rb") as fh:
        for g in groups:
            a, b = g[0][0], g[-1][0] + g[-1][1]
            raw = _read_group(fh, a, b, path)
            try:
                rec = message_records(raw, path, known)
                piece = fast_series(raw, smap, path, records=rec, allow_missing=True)
                if piece is None:
                    piece = _reference(rec, smap, path)
            except InputError:
                raise
            except Exception as exc:  # a corrupt chunk: decoders raise what they raise
                raise InputError(
                    f"corrupt MCAP data in the chunks at bytes {a}-{b} ({type(exc).__name__}: {exc})", path=path
                ) from None
            yield piece
    channels.update(known[1])


def _read_group(fh: Any, a: int, b: int, path: Path) -> memoryview:
    """Bytes ``[a, b)`` of the file behind the magic, read into one buffer (no copy to prepend it)."""
    from fdtde.io.mcap.format import MAGIC

    buf = bytearray(len(MAGIC) + b - a)
    buf[: len(MAGIC)] = MAGIC
    view = memoryview(buf)
    fh.seek(a)
    got = fh.readinto(view[len(MAGIC) :])
    if got != b - a:
        raise InputError(f"the chunks at bytes {a}-{b} are cut short", path=path)
    return view


def _reference(records: tuple, smap: SignalMap, path: Path) -> Series:
    """A group's messages through the reference decoders, one at a time (what the fast path does not read)."""
    from mcap.records import Schema

    from fdtde.io.foreign.fastmap import u64_at, uint_at
    from fdtde.io.foreign.sources import Samples, decoder_factories

    offs, buf, schemas, channels = records
    samples = Samples(smap, path)
    wanted = {s.topic for s in smap.signals.values()}
    chan = uint_at(buf, offs, 9, 2).astype(np.int64)
    lens, logt, pubt = (u64_at(buf, offs, at).astype(np.int64) for at in (1, 15, 23))
    decoders: dict[int, Any] = {}
    for i, o in enumerate(offs.tolist()):
        cid = int(chan[i])
        if cid not in channels or channels[cid][1] not in wanted:
            continue
        sid, topic, enc = channels[cid]
        if cid not in decoders:
            sch = schemas.get(sid)
            schema = None if sch is None else Schema(id=sid, name=sch[0], encoding=sch[1], data=sch[2])
            dec = None
            for f in decoder_factories():
                dec = f.decoder_for(enc, schema)
                if dec is not None:
                    break
            if dec is None:
                raise InputError(f"topic {topic}: no decoder for message encoding {enc!r}", path=path)
            decoders[cid] = dec
        data = buf[o + 31 : o + 9 + int(lens[i])].tobytes()
        samples.add(topic, decoders[cid](data), int(logt[i]), int(pubt[i]))
    return samples.series()
