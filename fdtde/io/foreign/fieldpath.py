"""Extract a value at a field path from a decoded message (dicts, lists, objects)."""

from __future__ import annotations

from typing import Any


class FieldError(LookupError):
    """The path does not exist in the message; ``available`` lists what does at that level."""

    def __init__(self, path: str, at: str, available: list[str]) -> None:
        self.available = available
        super().__init__(f"no field {at!r} in {path!r} (there: {', '.join(available) or 'nothing'})")


def _names(obj: Any) -> list[str]:
    if isinstance(obj, dict):
        return sorted(map(str, obj))
    slots = getattr(obj, "__slots__", None)
    if slots:
        return sorted(s for s in slots if not s.startswith("_"))
    fields = getattr(obj, "DESCRIPTOR", None)
    if fields is not None and hasattr(fields, "fields"):
        return sorted(f.name for f in fields.fields)
    return sorted(n for n in dir(obj) if not n.startswith("_"))[:20]


def get_path(obj: Any, parts: list[str | int], text: str) -> Any:
    """Follow ``parts`` (from :func:`fdtde.io.foreign.signalmap.parse_field_path`) into ``obj``.

    Parameters
    ----------
    obj : object
        A decoded message.
    parts : list of str or int
        Attribute names and indices.
    text : str
        The path as written, for messages.

    Returns
    -------
    object
    """
    cur = obj
    for p in parts:
        if isinstance(p, int):
            try:
                cur = cur[p]
            except (IndexError, TypeError, KeyError):
                n = len(cur) if hasattr(cur, "__len__") else 0
                raise FieldError(text, f"[{p}]", [f"[0..{n - 1}]"] if n else []) from None
        elif isinstance(cur, dict):
            if p not in cur:
                raise FieldError(text, p, _names(cur))
            cur = cur[p]
        else:
            if not hasattr(cur, p):
                raise FieldError(text, p, _names(cur))
            cur = getattr(cur, p)
    return cur


def as_seconds(value: Any) -> float:
    """A number, or a ROS-style stamp (``sec``/``nanosec``, ``secs``/``nsecs``, protobuf ``seconds``/``nanos``)."""
    if isinstance(value, (int, float)):
        return float(value)
    for s, ns in (("sec", "nanosec"), ("secs", "nsecs"), ("seconds", "nanos")):
        if isinstance(value, dict) and s in value:
            return float(value[s]) + float(value.get(ns, 0)) * 1e-9
        if hasattr(value, s):
            return float(getattr(value, s)) + float(getattr(value, ns, 0)) * 1e-9
    raise TypeError(f"not a time stamp: {value!r}")
