"""Report pages: one Markdown page and one self-contained HTML page (figures embedded) plus every
table as CSV, written atomically into a reports folder.

Sections are added in order with :meth:`Report.heading`, :meth:`Report.text`,
:meth:`Report.table` (a pandas DataFrame) and :meth:`Report.figure` (a PNG written by a function
of :mod:`neuromap.report.figures`).
"""
from __future__ import annotations

import base64
import html
import re
from pathlib import Path

import pandas as pd

from neuromap.atomic import OutputDir


def _slug(s: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", s.lower()).strip("_")


class Report:
    def __init__(self, title: str, out_dir):
        self.title = title
        self.out = OutputDir(out_dir)
        self.blocks: list[tuple] = []

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(("h", level, text))

    def text(self, md: str) -> None:
        self.blocks.append(("p", md.strip()))

    def table(self, name: str, df: pd.DataFrame, caption: str = "", floatfmt: str = ".4g") -> None:
        df.to_csv(self.out.path(f"tables/{_slug(name)}.csv"), index=False)
        self.blocks.append(("t", name, df, caption, floatfmt))

    def figure_path(self, name: str) -> Path:
        """Where a figure function should write PNG ``name``; then call :meth:`figure`."""
        return self.out.path(f"figures/{_slug(name)}.png")

    def figure(self, name: str, caption: str) -> None:
        self.blocks.append(("f", _slug(name), caption))

    # ---- rendering ----------------------------------------------------------------------
    def _markdown(self) -> str:
        out = [f"# {self.title}", ""]
        for b in self.blocks:
            if b[0] == "h":
                out += ["#" * b[1] + " " + b[2], ""]
            elif b[0] == "p":
                out += [b[1], ""]
            elif b[0] == "t":
                _, name, df, cap, ff = b
                if cap:
                    out += [f"*{cap}* (`tables/{_slug(name)}.csv`)", ""]
                out += [df.to_markdown(index=False, floatfmt=ff) if _has_tabulate() else _md_table(df, ff), ""]
            elif b[0] == "f":
                out += [f"![{b[2]}](figures/{b[1]}.png)", "", f"*{b[2]}*", ""]
        return "\n".join(out) + "\n"

    def _html(self) -> str:
        parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(self.title)}</title>",
                 "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.45}"
                 "table{border-collapse:collapse;font-size:13px;margin:.5em 0}td,th{border:1px solid #bbb;"
                 "padding:3px 7px;text-align:right}th{background:#eee}img{max-width:100%}"
                 "figcaption{font-style:italic;font-size:13px}code{background:#f4f4f4}</style></head><body>",
                 f"<h1>{html.escape(self.title)}</h1>"]
        for b in self.blocks:
            if b[0] == "h":
                parts.append(f"<h{b[1]}>{html.escape(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                parts.append(_md_to_html(b[1]))
            elif b[0] == "t":
                _, name, df, cap, ff = b
                if cap:
                    parts.append(f"<p><em>{html.escape(cap)}</em></p>")
                parts.append(df.to_html(index=False, float_format=lambda v: format(v, ff), border=0))
            elif b[0] == "f":
                data = base64.b64encode(self.out.path(f"figures/{b[1]}.png").read_bytes()).decode()
                parts.append(f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(b[2])}'>"
                             f"<figcaption>{html.escape(b[2])}</figcaption></figure>")
        parts.append("</body></html>")
        return "\n".join(parts)

    def write(self, stem: str = "report") -> Path:
        self.out.write_text(f"{stem}.md", self._markdown())
        self.out.write_text(f"{stem}.html", self._html())
        return self.out.commit()

    def discard(self) -> None:
        self.out.discard()


def _has_tabulate() -> bool:
    try:
        import tabulate  # noqa: F401
        return True
    except ImportError:
        return False


def _fmt(v, ff):
    if isinstance(v, float):
        return format(v, ff)
    return str(v)


def _md_table(df: pd.DataFrame, ff: str) -> str:
    cols = [str(c) for c in df.columns]
    rows = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for r in df.itertuples(index=False):
        rows.append("| " + " | ".join(_fmt(v, ff).replace("|", "/") for v in r) + " |")
    return "\n".join(rows)


def _md_to_html(md: str) -> str:
    """Paragraphs, bullet lists, `code` and **bold**: enough for the report's own text."""
    out = []
    for para in md.split("\n\n"):
        lines = para.splitlines()
        esc = [html.escape(line) for line in lines]
        esc = [re.sub(r"\*\*(.+?)\*\*", r"<b>\1</b>", re.sub(r"`(.+?)`", r"<code>\1</code>", line)) for line in esc]
        if all(line.lstrip().startswith(("- ", "* ")) for line in lines):
            out.append("<ul>" + "".join(f"<li>{line.lstrip()[2:]}</li>" for line in esc) + "</ul>")
        else:
            out.append("<p>" + " ".join(esc) + "</p>")
    return "\n".join(out)
