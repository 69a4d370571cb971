"""Self-contained report folders: ``index.html`` (no scripts, fonts or CDNs), Markdown, PNG, CSV.

A report is a list of :class:`Section`: a title, a paragraph, an optional table and optional
figures with captions. Every piece of text is HTML-escaped (file names and metadata come
from logs); figures are referenced relatively, so the folder opens offline anywhere.
"""

from __future__ import annotations

import html
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from collections.abc import Sequence

from fdtde.report.markdown import csv_text, fmt, md_table

CSS = """body{font:15px/1.45 system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:72rem;margin:2rem auto;
padding:0 1rem;color:#222}h1{font-size:1.6rem}h2{font-size:1.25rem;margin-top:2rem;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:.6rem 0;font-size:.9rem}th,td{border:1px solid #ccc;padding:.25rem .5rem;
text-align:right}th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}figure{margin:1rem 0}
img{max-width:100%;border:1px solid #eee}figcaption{font-size:.9rem;color:#444}.note{color:#555}"""


@dataclass
class Figure:
    """A PNG file in the report folder and what to look for in it."""

    file: str
    caption: str


@dataclass
class Section:
    """One part of a report."""

    title: str
    text: str = ""
    headers: Sequence[str] = ()
    rows: Sequence[Sequence[Any]] = ()
    figures: list[Figure] = field(default_factory=list)
    csv: str | None = None  # file name for the table as CSV


def _table_html(headers, rows) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(fmt(v))}</td>" for v in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def write_report(
    out: str | Path, title: str, sections: Sequence[Section], *, intro: str = "", figures_dir: str | Path | None = None
) -> Path:
    """Write ``index.html``, ``summary.md`` and the tables into ``out``, atomically as a folder.

    Parameters
    ----------
    out : str or Path
        The report folder (replaced as a whole).
    title : str
        Page title.
    sections : sequence of Section
        The content.
    intro : str
        A paragraph under the title.
    figures_dir : str or Path, optional
        Holds the PNG files the sections name; they are copied in.

    Returns
    -------
    Path
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        parts = [
            f"<!doctype html><html lang=en><head><meta charset=utf-8><title>{html.escape(title)}</title>"
            f"<meta name=viewport content='width=device-width,initial-scale=1'><style>{CSS}</style></head>"
            f"<body><h1>{html.escape(title)}</h1>"
        ]
        md = [f"# {title}", ""]
        if intro:
            parts.append(f"<p class=note>{html.escape(intro)}</p>")
            md += [intro, ""]
        for s in sections:
            parts.append(f"<h2>{html.escape(s.title)}</h2>")
            md += [f"## {s.title}", ""]
            if s.text:
                parts.append(f"<p>{html.escape(s.text)}</p>")
                md += [s.text, ""]
            if s.headers:
                parts.append(_table_html(s.headers, s.rows))
                md += [md_table(s.headers, s.rows), ""]
                if s.csv:
                    (tmp / s.csv).write_text(csv_text(s.headers, s.rows), encoding="utf-8")
                    parts.append(f"<p class=note><a href='{html.escape(s.csv)}'>{html.escape(s.csv)}</a></p>")
            for f in s.figures:
                if figures_dir is not None and (Path(figures_dir) / f.file).is_file():
                    shutil.copyfile(Path(figures_dir) / f.file, tmp / f.file)
                parts.append(
                    f"<figure><img src='{html.escape(f.file)}' alt='{html.escape(f.caption)}'>"
                    f"<figcaption>{html.escape(f.caption)}</figcaption></figure>"
                )
                md += [f"![{f.caption}]({f.file})", "", f"*{f.caption}*", ""]
        parts.append("</body></html>")
        (tmp / "index.html").write_text("".join(parts), encoding="utf-8")
        (tmp / "summary.md").write_text("\n".join(md) + "\n", encoding="utf-8")
        os.chmod(tmp, 0o755)
        if out.exists():
            old = out.with_name(f".{out.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(out, old)
            os.replace(tmp, out)
            shutil.rmtree(old)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
