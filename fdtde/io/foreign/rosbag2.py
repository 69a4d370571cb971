"""ROS 2 bags as ROS 2 writes them: a directory with ``metadata.yaml`` and its storage files.

``ros2 bag record`` writes a folder, not a file: ``metadata.yaml`` (storage plugin, the
storage files in order, topics and counts) and one or more storage files, split by size or
duration (``bag_0.mcap``, ``bag_1.mcap``, … or ``.db3`` for the SQLite plugin).

* **MCAP storage** — each storage file is read in order by fdtde's own MCAP path (the fast
  offset-learning path for fixed-length messages, the ``mcap-ros2-support`` decoder otherwise),
  and the series of the splits are joined; :func:`fdtde.io.reader.open_log` streams the splits
  group by group of their chunks instead (:mod:`fdtde.io.foreign.mapped`).
* **SQLite storage** (``.db3``), and bags whose files are compressed as a whole — read with
  ``rosbags`` (a maintained pure-Python rosbag reader): it parses the metadata, opens the
  splits in order and deserializes CDR messages from the definitions stored in the bag
  (the standard ROS 2 Humble types when a bag has none).

Time stamps follow the signal map's ``[time]`` as for MCAP files: ``log_time`` is the
time the recorder received the message (SQLite bags hold no other; ``publish_time`` is the
same there), a field path such as ``header.stamp`` takes the message's own stamp.
"""

from __future__ import annotations

from pathlib import Path, PurePath
from typing import Any

import numpy as np

from fdtde._util.errors import InputError
from fdtde.io.foreign.fieldpath import FieldError, as_seconds, get_path
from fdtde.io.foreign.signalmap import SignalMap, parse_field_path

#: storage plugins fdtde reads
STORAGES = ("mcap", "sqlite3")


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` is a directory (a rosbag2 bag, or a mistake :func:`bag_layout` explains).

    Parameters
    ----------
    path : str or Path
        A command's log argument.

    Returns
    -------
    bool
    """
    return Path(path).is_dir()


def bag_layout(path: str | Path) -> dict[str, Any]:
    """The storage plugin, compression and storage files of a bag, from its ``metadata.yaml``.

    Parameters
    ----------
    path : str or Path
        The bag directory.

    Returns
    -------
    dict
        ``storage`` (``mcap`` or ``sqlite3``), ``compression`` (``""``, ``"file"`` or
        ``"message"``), ``files`` (paths in recording order), ``topics`` (name to type).

    Raises
    ------
    InputError
        No ``metadata.yaml`` (the message says what a bag holds), unreadable YAML, an unknown
        storage plugin, or a storage file the metadata lists but the folder lacks.
    """
    path = Path(path)
    meta_file = path / "metadata.yaml"
    if not meta_file.is_file():
        present = sorted(p.name for p in path.iterdir())[:8]
        raise InputError(
            "a directory, but not a rosbag2 bag: it has no metadata.yaml (a bag holds "
            "metadata.yaml and its .mcap or .db3 storage files; here: "
            f"{', '.join(present) or 'nothing'})",
            path=path,
        )
    from ruamel.yaml import YAML, YAMLError

    try:
        doc = YAML(typ="safe").load(meta_file.read_text(encoding="utf-8"))
        info = doc["rosbag2_bagfile_information"]
        storage = str(info["storage_identifier"])
        names = [PurePath(str(x)).name for x in info["relative_file_paths"]]
        topics = {
            t["topic_metadata"]["name"]: t["topic_metadata"]["type"] for t in info.get("topics_with_message_count", [])
        }
    except (YAMLError, UnicodeDecodeError) as exc:
        raise InputError(f"unreadable YAML ({type(exc).__name__})", path=meta_file) from None
    except (KeyError, TypeError) as exc:
        raise InputError(f"not rosbag2 metadata (missing {exc})", path=meta_file) from None
    if storage not in STORAGES:
        raise InputError(f"storage plugin {storage!r} is not one fdtde reads ({', '.join(STORAGES)})", path=meta_file)
    files = [path / n for n in names]
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise InputError(f"metadata.yaml lists storage file(s) the bag lacks: {', '.join(missing)}", path=path)
    if not files:
        raise InputError("metadata.yaml lists no storage file", path=path)
    mode = str(info.get("compression_mode", "") or "").lower()
    return {"storage": storage, "compression": "" if mode in ("", "none") else mode, "files": files, "topics": topics}


def check_topics(path: str | Path, layout: dict[str, Any], smap: SignalMap) -> None:
    """Refuse a map naming a topic the bag's metadata does not list (naming those it does).

    Parameters
    ----------
    path : str or Path
        The bag.
    layout : dict
        :func:`bag_layout` of it.
    smap : SignalMap
        The map.
    """
    wanted = {s.topic for s in smap.signals.values() if s.topic}
    absent = sorted(wanted - set(layout["topics"])) if layout["topics"] else []
    if absent:
        raise InputError(
            f"no topic(s) {', '.join(absent)} in the bag (topics: {', '.join(sorted(layout['topics'])) or 'none'})",
            path=path,
        )


def join_parts(parts: list[dict[str, tuple[np.ndarray, np.ndarray]]]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The series of a bag's splits joined in order.

    Parameters
    ----------
    parts : list of dict
        One ``{signal: (times, values)}`` per split.

    Returns
    -------
    dict
        ``{signal: (times, values)}``.
    """
    return {
        name: (np.concatenate([p[name][0] for p in parts]), np.concatenate([p[name][1] for p in parts]))
        for name in parts[0]
    }


def read_with_rosbags(path: Path, smap: SignalMap) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The mapped signals of a bag read by the rosbags library (SQLite storage, file-compressed MCAP).

    Parameters
    ----------
    path : Path
        The bag directory.
    smap : SignalMap
        Where the signals are.

    Returns
    -------
    dict
        ``{signal: (times [s], values in SI)}``.

    Raises
    ------
    InputError
        An unreadable or damaged bag, a field the messages lack, a signal without samples.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError
    from rosbags.typesys import Stores, get_typestore

    paths = {n: (parse_field_path(s.field) if s.field else []) for n, s in smap.signals.items()}
    tpath = None if smap.time.source in ("log_time", "publish_time") else parse_field_path(smap.time.source)
    acc: dict[str, tuple[list, list]] = {n: ([], []) for n in smap.signals}
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            conns = [c for c in reader.connections if c.topic in {s.topic for s in smap.signals.values()}]
            for conn, stamp, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                t = stamp * 1e-9
                if tpath is not None:  # the message's own stamp where it has one
                    try:
                        t = as_seconds(get_path(msg, tpath, smap.time.source))
                    except (FieldError, TypeError):
                        pass
                for name, spec in smap.signals.items():
                    if spec.topic != conn.topic:
                        continue
                    try:
                        v = get_path(msg, paths[name], spec.field or "") if paths[name] else msg
                    except FieldError as exc:
                        raise InputError(f"topic {conn.topic}: {exc}", path=path) from None
                    acc[name][0].append(t)
                    acc[name][1].append(float(v))  # type: ignore[arg-type]  # a numeric field
    except InputError:
        raise
    except (AnyReaderError, ReaderError, FileNotFoundError) as exc:
        raise InputError(f"not a readable rosbag2 bag ({exc})", path=path) from None
    except Exception as exc:  # the SQLite and CDR layers raise many types on damaged bags
        raise InputError(f"damaged rosbag2 bag ({type(exc).__name__}: {exc})", path=path) from None
    out = {}
    for name, (ts, vs) in acc.items():
        if not ts:
            raise InputError(f"no sample of signal {name} (topic {smap.signals[name].topic})", path=path)
        out[name] = (np.asarray(ts), smap.signals[name].to_si(np.asarray(vs)))
    return out
