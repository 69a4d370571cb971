"""Readers of other tools' logs through a signal map: MCAP (json, ROS 2 cdr, protobuf), CSV, MAT, TDMS.

Each returns, per mapped signal, raw ``(time [s], value [SI])`` arrays with the
map's scale and offset applied. Alignment onto one uniform time base is
:mod:`fdtde.io.foreign.resample`'s job. The file type is taken from the content (magic
bytes) and must agree with the extension.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Callable

import numpy as np

from fdtde._util.errors import InputError
from fdtde.io.mcap.format import MAGIC, Cut, Op, buffer_reader, plausible_chunk_size, top_records
from fdtde.io.foreign.fieldpath import FieldError, as_seconds, get_path
from fdtde.io.foreign.rosbag2 import bag_layout, check_topics, join_parts, read_with_rosbags
from fdtde.io.foreign.signalmap import SignalMap, parse_field_path

Series = dict[str, tuple[np.ndarray, np.ndarray]]


@dataclass
class SourceReport:
    """What the reader saw: the file kind, and salvage information for cut-short MCAP files."""

    kind: str
    truncated: bool = False
    lost: dict[str, Any] = field(default_factory=dict)


def sniff(path: Path) -> str:
    """``mcap``, ``mat5``, ``mat73``, ``tdms`` or ``csv``, from the content; checked against the extension."""
    with path.open("rb") as fh:
        head = fh.read(1024)
    if not head:
        raise InputError("empty file (0 bytes)", path=path)
    if head.startswith(MAGIC):
        kind = "mcap"
    elif head.startswith(b"TDSm"):
        kind = "tdms"
    elif head.startswith(b"MATLAB ") and b"MAT-file" in head[:32]:
        kind = "mat73" if head.startswith(b"MATLAB 7.3") else "mat5"
    elif b"\x00" in head:
        kind = "binary"
    else:
        kind = "csv"
    ext = path.suffix.lower()
    expected = {".mcap": {"mcap"}, ".csv": {"csv"}, ".txt": {"csv"}, ".mat": {"mat5", "mat73"}, ".tdms": {"tdms"}}.get(
        ext
    )
    if expected is not None and kind not in expected:
        raise InputError(f"the extension says {ext[1:]} but the content is {kind}", path=path)
    if kind == "binary":
        raise InputError("unknown binary format (not MCAP, MAT or TDMS)", path=path)
    return kind


def read_sources(path: str | Path, smap: SignalMap, *, salvage: bool = False) -> tuple[Series, SourceReport]:
    """Raw series of every mapped signal of ``path``.

    Parameters
    ----------
    path : str or Path
        The log: a file, or a rosbag2 bag directory (:mod:`fdtde.io.foreign.rosbag2`).
    smap : SignalMap
        Where the signals are.
    salvage : bool
        Recover the complete chunks of a cut-short MCAP file.

    Returns
    -------
    tuple
        ``(series, report)``.

    Raises
    ------
    InputError
        Unreadable file, missing topic, column or field (the message lists what exists).
    """
    path = Path(path)
    if path.is_dir():  # a rosbag2 bag, as ROS 2 writes it
        return read_bag(path, smap, salvage=salvage)
    if not path.is_file():
        raise InputError("no such file", path=path)
    kind = sniff(path)
    if kind == "mcap":
        return _read_mcap(path, smap, salvage)
    if kind in ("mat5", "mat73"):
        return _read_columns(path, smap, _mat_columns(path, kind)), SourceReport(kind)
    if kind == "tdms":
        return _read_columns(path, smap, _tdms_columns(path)), SourceReport(kind)
    return _read_columns(path, smap, _csv_columns(path)), SourceReport(kind)


# --- column formats -------------------------------------------------------------------------


def _csv_delimiter(path: Path) -> str | None:
    """The delimiter of a CSV's first data line (``,``, ``;``, tab or ``|``), as pandas' sniffer would find it."""
    import csv

    try:
        with path.open("r", encoding="utf-8", errors="replace") as fh:
            lines = [ln for ln in (fh.readline() for _ in range(64)) if ln and not ln.lstrip().startswith("#")]
    except OSError:
        return None
    if not lines:
        return None
    try:
        return csv.Sniffer().sniff(lines[0], delimiters=",;\t|").delimiter
    except csv.Error:
        return None


def _csv_columns(path: Path) -> dict[str, np.ndarray]:
    sep = _csv_delimiter(path)
    if sep:
        from fdtde.io.foreign.numeric_csv import numeric_columns

        try:
            plain = numeric_columns(path.read_bytes(), sep)
        except OSError as exc:
            raise InputError(f"cannot read ({exc.strerror or exc})", path=path) from None
        if plain is not None:
            return plain
    import pandas as pd

    try:
        try:  # the C parser once the delimiter is known: some 50x faster than the sniffing python one
            df = pd.read_csv(path, sep=sep, engine="c", comment="#") if sep else None
        except (ValueError, pd.errors.ParserError):
            df = None
        if df is None:
            df = pd.read_csv(path, sep=None, engine="python", comment="#")
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise InputError(f"not a readable CSV file ({exc})", path=path) from None
    out = {}
    for c in df.columns:
        col = pd.to_numeric(df[c], errors="coerce")
        out[str(c).strip()] = col.to_numpy(dtype=float)
    return out


def _mat_columns(path: Path, kind: str) -> dict[str, np.ndarray]:
    if kind == "mat73":
        try:
            import h5py
        except ImportError:
            raise InputError(
                "MATLAB v7.3 files are HDF5: install h5py (pip install 'fdtde[mat73]') or save with -v7", path=path
            ) from None
        out = {}
        with h5py.File(path, "r") as f:

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "fiu":
                    out[name.replace("/", ".")] = np.asarray(obj[()], dtype=float).ravel()

            f.visititems(visit)
        return out
    from scipy.io import loadmat

    try:
        m = loadmat(path, squeeze_me=True, struct_as_record=False)
    except (ValueError, NotImplementedError, TypeError) as exc:
        raise InputError(f"not a readable MAT file ({exc})", path=path) from None
    out = {}

    def walk(prefix: str, v: Any) -> None:
        if hasattr(v, "_fieldnames"):
            for f in v._fieldnames:
                walk(f"{prefix}.{f}" if prefix else f, getattr(v, f))
        elif isinstance(v, np.ndarray) and v.dtype.kind in "fiu":
            out[prefix] = v.astype(float).ravel()
        elif isinstance(v, (int, float)):
            out[prefix] = np.array([float(v)])

    for k, v in m.items():
        if not k.startswith("__"):
            walk(k, v)
    return out


def _tdms_columns(path: Path) -> dict[str, np.ndarray]:
    try:
        from nptdms import TdmsFile
    except ImportError:
        raise InputError("reading TDMS needs npTDMS: pip install 'fdtde[tdms]'", path=path) from None
    try:
        f = TdmsFile.read(path)
    except Exception as exc:  # npTDMS raises many types on damaged files
        raise InputError(f"not a readable TDMS file ({type(exc).__name__}: {exc})", path=path) from None
    out = {}
    for g in f.groups():
        for ch in g.channels():
            data = np.asarray(ch[:])
            if data.dtype.kind in "fiu":
                out[f"{g.name}/{ch.name}"] = data.astype(float)
    return out


def _read_columns(path: Path, smap: SignalMap, cols: dict[str, np.ndarray]) -> Series:
    tcol = smap.time.column
    if smap.kind == "mcap":
        from fdtde.io.foreign.signalmap import shipped_map_hint

        raise InputError(
            f"the map {Path(smap.path).name} is for MCAP logs and ROS 2 bags (its signals name topics), not for a "
            f"{path.suffix.lstrip('.').upper() or 'column'} file: use a map whose signals name columns "
            f"(shipped: {shipped_map_hint('columns')})",
            path=path,
        )
    if not tcol:
        raise InputError('column formats need [time] column = "..." in the map', path=path)
    have = ", ".join(sorted(cols)) or "none"
    if tcol not in cols:
        raise InputError(f"no time column {tcol!r} (columns: {have})", path=path)
    t = cols[tcol] * smap.time.scale + smap.time.offset
    out = {}
    for name, spec in smap.signals.items():
        if not spec.column:
            raise InputError(f'signal {name} needs a column = "..." for this file type', path=path)
        if spec.column not in cols:
            raise InputError(f"no column {spec.column!r} for signal {name} (columns: {have})", path=path)
        v = cols[spec.column]
        if v.shape != t.shape:
            raise InputError(f"column {spec.column!r} has {v.size} values, the time column {t.size}", path=path)
        out[name] = (t, spec.to_si(v))
    return out


# --- MCAP -------------------------------------------------------------------------------------


class _JsonDecoderFactory:
    """``json`` messages (with or without a jsonschema) as Python objects."""

    def decoder_for(self, message_encoding: str, schema: Any) -> Callable[[bytes], Any] | None:
        return json.loads if message_encoding == "json" else None


def decoder_factories() -> list:
    """The ``mcap`` decoder factories fdtde reads messages with: JSON, and ROS 2 and protobuf where installed.

    Returns
    -------
    list
    """
    out: list = [_JsonDecoderFactory()]
    try:
        from mcap_ros2.decoder import DecoderFactory as Ros2

        out.append(Ros2())
    except ImportError:  # pragma: no cover - a core extra in practice
        pass
    try:
        from mcap_protobuf.decoder import DecoderFactory as Proto

        out.append(Proto())
    except ImportError:
        pass
    return out


def _check_lengths(path: Path, raw: bytes) -> None:
    """Walk top-level records; refuse a length field pointing past the end (hostile or cut)."""
    view = memoryview(raw)
    try:
        for rec in top_records(buffer_reader(view), len(raw), stop_at=(Op.FOOTER,)):
            if rec.op == Op.CHUNK and rec.length >= 32:  # never let a hostile size reach the decompressor
                (size,) = struct.unpack_from("<Q", view, rec.body + 16)
                if not plausible_chunk_size(size, rec.length):
                    raise InputError(
                        f"chunk at byte {rec.pos} claims {size} bytes uncompressed from {rec.length}; "
                        "the file is corrupt",
                        path=path,
                    )
    except Cut as cut:
        raise _Cut(cut.offset) from None


class _Cut(Exception):
    def __init__(self, offset: int) -> None:
        self.offset = offset


def _read_mcap(path: Path, smap: SignalMap, salvage: bool, fast: bool = True) -> tuple[Series, SourceReport]:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    raw = path.read_bytes()
    report = SourceReport("mcap")
    try:
        _check_lengths(path, raw)
    except _Cut as cut:
        if not salvage:
            raise InputError(
                f"truncated at byte {cut.offset} of {len(raw)}: the recording was cut off; "
                "--salvage (salvage=True in Python) recovers the complete chunks",
                path=path,
            ) from None
        report.truncated = True
        report.lost = {"cut_at_byte": cut.offset, "file_bytes": len(raw)}
        raw = raw[: cut.offset]
    if fast and not report.truncated:
        from fdtde.io.foreign.fastmap import fast_series

        got = fast_series(raw, smap, path)
        if got is not None:
            return got, report
    topics_wanted = {s.topic for s in smap.signals.values() if s.topic}
    samples = Samples(smap, path)
    import io

    reader = make_reader(io.BytesIO(raw), decoder_factories=decoder_factories()) if not report.truncated else None
    try:
        if reader is None:
            from mcap.reader import NonSeekingReader

            reader = NonSeekingReader(io.BytesIO(raw), decoder_factories=decoder_factories())
        it = reader.iter_decoded_messages(topics=sorted(topics_wanted) or None, log_time_order=False)
        for _schema, channel, message, decoded in it:
            samples.add(channel.topic, decoded, message.log_time, message.publish_time)
    except InputError:
        raise
    except (McapError, struct.error, ValueError, EOFError, KeyError, TypeError) as exc:
        if not salvage:
            raise InputError(f"not a readable MCAP file ({type(exc).__name__}: {exc})", path=path) from None
        report.truncated = True
        report.lost.setdefault("error", f"{type(exc).__name__}: {exc}")
    except Exception as exc:  # zstd/lz4/CRC errors are not McapErrors
        if not salvage:
            raise InputError(f"corrupt MCAP data ({type(exc).__name__}: {exc})", path=path) from None
        report.truncated = True
        report.lost.setdefault("error", f"{type(exc).__name__}: {exc}")
    missing = sorted(t for t in topics_wanted if t not in samples.seen)
    if missing and not report.truncated:
        all_topics = _all_topics(raw)
        raise InputError(
            f"no message on topic(s) {', '.join(missing)} (topics in the file: {', '.join(all_topics) or 'none'})",
            path=path,
        )
    for name, (ts, _) in samples.acc.items():
        if not ts:
            raise InputError(
                f"no sample of signal {name} in "
                + ("a complete chunk of this cut-short file" if report.truncated else "the file"),
                path=path,
            )
    return samples.series(), report


class Samples:
    """The mapped signals' samples of decoded messages, in the order they come (the reference path).

    Parameters
    ----------
    smap : SignalMap
        Where the signals are.
    path : str or Path
        Named in errors.
    """

    def __init__(self, smap: SignalMap, path) -> None:
        self.smap, self.path = smap, path
        self.paths = {n: (parse_field_path(s.field) if s.field else []) for n, s in smap.signals.items()}
        self.tpath = None if smap.time.source in ("log_time", "publish_time") else parse_field_path(smap.time.source)
        self.acc: dict[str, tuple[list, list]] = {n: ([], []) for n in smap.signals}
        self.seen: dict[str, int] = {}

    def add(self, topic: str, decoded: Any, log_time: int, publish_time: int) -> None:
        """Take the mapped fields of one decoded message.

        Parameters
        ----------
        topic : str
        decoded : object
            The decoded message.
        log_time, publish_time : int
            The record's times [ns].
        """
        smap = self.smap
        self.seen[topic] = self.seen.get(topic, 0) + 1
        for name, spec in smap.signals.items():
            if spec.topic != topic:
                continue
            try:
                v = get_path(decoded, self.paths[name], spec.field or "") if self.paths[name] else decoded
            except FieldError as exc:
                raise InputError(f"topic {topic}: {exc}", path=self.path) from None
            t = log_time * 1e-9
            if self.tpath is None:
                t = (log_time if smap.time.source == "log_time" else publish_time) * 1e-9
            else:  # a stamp field where the message has one; log_time elsewhere
                try:
                    t = as_seconds(get_path(decoded, self.tpath, smap.time.source))
                except (FieldError, TypeError):
                    pass
            self.acc[name][0].append(t)
            self.acc[name][1].append(float(v))

    def series(self) -> Series:
        """Time and scaled values of every signal (empty where none came); the samples are then cleared.

        Returns
        -------
        dict of str to (ndarray, ndarray)
        """
        out = {
            name: (np.asarray(ts, dtype=float), self.smap.signals[name].to_si(np.asarray(vs, dtype=float)))
            for name, (ts, vs) in self.acc.items()
        }
        self.acc = {n: ([], []) for n in self.smap.signals}
        return out


def _all_topics(raw: bytes) -> list[str]:
    import io

    from mcap.reader import make_reader

    try:
        summary = make_reader(io.BytesIO(raw)).get_summary()
        if summary is not None:
            return sorted({c.topic for c in summary.channels.values()})
    except Exception:  # best effort for an error message
        pass
    return []


def read_bag(path: str | Path, smap: SignalMap, *, salvage: bool = False):
    """Raw series of every mapped signal of a bag, its splits joined in order.

    Parameters
    ----------
    path : str or Path
        The bag directory.
    smap : SignalMap
        Where the signals are (topics and field paths, as for an MCAP file).
    salvage : bool
        Recover the complete chunks of a cut-short last MCAP split.

    Returns
    -------
    tuple
        ``(series, report)`` as :func:`read_sources` returns them.

    Raises
    ------
    InputError
        Not a bag, a missing storage file or topic, a field the messages lack.
    """
    layout = bag_layout(path)
    files = layout["files"]
    kind = f"rosbag2 ({layout['storage']}, {len(files)} file{'s' if len(files) > 1 else ''})"
    check_topics(path, layout, smap)
    if layout["storage"] == "mcap" and layout["compression"] != "file":
        parts, report = [], SourceReport(kind)
        for i, f in enumerate(files):
            series, rep = _read_mcap(f, smap, salvage and i == len(files) - 1)
            parts.append(series)
            if rep.truncated:
                report.truncated, report.lost = True, dict(rep.lost, file=f.name)
        return join_parts(parts), report
    return read_with_rosbags(Path(path), smap), SourceReport(kind)
