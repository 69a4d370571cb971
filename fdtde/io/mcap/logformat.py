"""fdtde's MCAP log format: topics, schemas, metadata keys (documented in docs/log-format.md).

* ``/eha/samples``, schema ``fdtde_msgs/msg/EhaSample`` (``ros2msg``, ``cdr``
  encoding): one message per sample with the core signals in SI units. A fixed
  52-byte little-endian CDR payload: Foxglove and PlotJuggler decode it from the
  registered schema text, and fdtde reads it with ``numpy`` at memory speed.
* ``/fdtde/extra``, schema ``fdtde_msgs/msg/EhaExtra``: optional further float64
  signals (simulation ground truth, controller internals), field names and units
  in the schema text.
* Metadata record ``fdtde``: ``format``, ``format_version``, ``software_version``,
  ``start_ns``, ``sample_period_s``, ``healthy``, ``source`` and, as a string of
  JSON under ``json``, the whole metadata (preset and every parameter, scenario,
  seed, fault ground truth, controller and gains, estimator settings).

``log_time`` and ``publish_time`` are both the sample time in ns (PlotJuggler
plots against ``publish_time``).
"""

from __future__ import annotations

import re

from fdtde.io.run import CORE_SIGNALS, UNITS

FORMAT = "fdtde-log"
FORMAT_VERSION = "1"
SAMPLES_TOPIC = "/eha/samples"
EXTRA_TOPIC = "/fdtde/extra"
SAMPLES_SCHEMA = "fdtde_msgs/msg/EhaSample"
EXTRA_SCHEMA = "fdtde_msgs/msg/EhaExtra"
METADATA_NAME = "fdtde"
CDR_LE_HEADER = b"\x00\x01\x00\x00"
#: fields of the samples message, in order: time since start, then the core signals
SAMPLE_FIELDS = ("t",) + CORE_SIGNALS
_DESCRIPTIONS = {
    "t": "time since the start of the recording",
    "y": "rod position",
    "y_d": "reference position",
    "p1": "chamber 1 pressure",
    "p2": "chamber 2 pressure",
    "u": "servo-valve command",
}


def schema_text(fields: tuple[str, ...], title: str) -> str:
    """ROS 2 ``.msg`` text with one float64 per field, units in comments.

    Parameters
    ----------
    fields : tuple of str
        Field names.
    title : str
        Message name.

    Returns
    -------
    str
    """
    lines = [f"# {title}: fdtde log, SI units"]
    for f in fields:
        desc = _DESCRIPTIONS.get(f, f)
        lines.append(f"float64 {f}  # {desc} [{UNITS.get(f, '1')}]")
    return "\n".join(lines) + "\n"


_FIELD_RE = re.compile(r"^\s*float64\s+([A-Za-z_][A-Za-z0-9_]*)\s*(#.*)?$")


def parse_schema_fields(text: str) -> tuple[str, ...] | None:
    """Field names of a schema written by :func:`schema_text`, or None if it is not one."""
    names = []
    for line in text.splitlines():
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        m = _FIELD_RE.match(s)
        if not m:
            return None
        names.append(m.group(1))
    return tuple(names) or None
