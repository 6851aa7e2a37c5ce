"""Report pages: one Markdown page and one self-contained HTML page (figures embedded) plus every
table as CSV, written atomically into a reports folder.

Sections are added in order with :meth:`Report.heading`, :meth:`Report.text`,
:meth:`Report.table` (a pandas DataFrame), :meth:`Report.figure` (a PNG written by a function
of :mod:`neuromap.report.figures`) and :meth:`Report.animation` (a GIF). Both pages open with a
table of contents linking every heading (GitHub's anchors, so the Markdown links work on GitHub
too); in tables, text columns are left-aligned and numeric columns right-aligned (units belong in
the column name, e.g. ``latency (s)``). ``tests/test_browser.py`` opens the HTML page in headless
Chromium and checks that it renders.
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

    def animation(self, name: str, src, caption: str, poster=None) -> None:
        """An animated GIF (``src``, e.g. from :mod:`neuromap.report.animate`), copied to
        ``figures/NAME.gif``; the HTML page embeds it, the Markdown page links it (``poster``: a
        PNG to show in the Markdown page instead of the moving image)."""
        import shutil

        shutil.copyfile(src, self.out.path(f"figures/{_slug(name)}.gif"))
        if poster is not None:
            shutil.copyfile(poster, self.out.path(f"figures/{_slug(name)}_poster.png"))
        self.blocks.append(("a", _slug(name), caption, poster is not None))

    # ---- rendering ----------------------------------------------------------------------
    def _anchors(self) -> list:
        """(level, text, anchor) of every heading; anchors are GitHub's (lower case, spaces to
        hyphens, punctuation dropped), made unique with -1, -2... as GitHub does."""
        seen, out = {}, []
        for b in self.blocks:
            if b[0] == "h":
                base = _anchor(b[2])
                n = seen.get(base, 0)
                seen[base] = n + 1
                out.append((b[1], b[2], base if n == 0 else f"{base}-{n}"))
        return out

    def _markdown(self) -> str:
        out = [f"# {self.title}", ""]
        toc = self._anchors()
        if toc:
            out += ["**Contents**", ""]
            top = min(lv for lv, _, _ in toc)
            out += [f"{'  ' * (lv - top)}- [{t}](#{a})" for lv, t, a in toc] + [""]
        for b in self.blocks:
            if b[0] == "h":
                out += ["#" * b[1] + " " + b[2], ""]
            elif b[0] == "p":
                out += [b[1], ""]
            elif b[0] == "t":
                _, name, df, cap, ff = b
                if cap:
                    out += [f"*{cap}* (`tables/{_slug(name)}.csv`)", ""]
                out += [_md_table(df, ff), ""]
            elif b[0] == "f":
                out += [f"![{b[2]}](figures/{b[1]}.png)", "", f"*{b[2]}*", ""]
            elif b[0] == "a":
                img = f"figures/{b[1]}_poster.png" if b[3] else f"figures/{b[1]}.gif"
                out += [f"[![{b[2]}]({img})](figures/{b[1]}.gif)", "", f"*{b[2]}* (animation: "
                        f"[`figures/{b[1]}.gif`](figures/{b[1]}.gif))", ""]
        return "\n".join(out) + "\n"

    def _html(self) -> str:
        parts = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(self.title)}</title>",
                 f"<style>{_CSS}</style></head><body>", f"<h1>{html.escape(self.title)}</h1>"]
        toc = self._anchors()
        if toc:
            parts.append("<nav id='contents'><h2 class='toc'>Contents</h2>" + _toc_html(toc) + "</nav>")
        anchors = iter(toc)
        for b in self.blocks:
            if b[0] == "h":
                _, _, a = next(anchors)
                parts.append(f"<h{b[1]} id='{a}'>{html.escape(b[2])} <a class='anchor' href='#{a}'>#</a></h{b[1]}>")
            elif b[0] == "p":
                parts.append(_md_to_html(b[1]))
            elif b[0] == "t":
                _, name, df, cap, ff = b
                parts.append(_html_table(df, ff, cap, f"tables/{_slug(name)}.csv"))
            elif b[0] == "f":
                data = base64.b64encode(self.out.path(f"figures/{b[1]}.png").read_bytes()).decode()
                parts.append(f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(b[2])}'>"
                             f"<figcaption>{html.escape(b[2])}</figcaption></figure>")
            elif b[0] == "a":
                data = base64.b64encode(self.out.path(f"figures/{b[1]}.gif").read_bytes()).decode()
                parts.append(f"<figure><img src='data:image/gif;base64,{data}' alt='{html.escape(b[2])}'>"
                             f"<figcaption>{html.escape(b[2])} (<a href='figures/{b[1]}.gif'>GIF</a>)"
                             "</figcaption></figure>")
        parts.append("</body></html>")
        return "\n".join(parts)

    def write(self, stem: str = "report") -> Path:
        self.out.write_text(f"{stem}.md", self._markdown())
        self.out.write_text(f"{stem}.html", self._html())
        return self.out.commit()

    def discard(self) -> None:
        self.out.discard()


_CSS = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.45;padding:0 1em}"
        "table{border-collapse:collapse;font-size:13px;margin:.3em 0 1em}td,th{border:1px solid #bbb;"
        "padding:3px 7px;vertical-align:top}th{background:#eee}th.txt,td.txt{text-align:left}"
        "th.num,td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}"
        "caption{caption-side:top;text-align:left;font-style:italic;font-size:13px;padding:.2em 0}"
        "img{max-width:100%}figcaption{font-style:italic;font-size:13px}code{background:#f4f4f4}"
        "nav#contents{background:#f7f7f7;border:1px solid #ddd;padding:.3em 1em;margin:1em 0}"
        "nav#contents ul{margin:.2em 0;padding-left:1.3em}h2.toc{font-size:1.1em;margin:.3em 0}"
        "a.anchor{color:#bbb;text-decoration:none;font-size:.8em}")


def _anchor(text: str) -> str:
    """GitHub's heading anchor: lower case, punctuation other than - and _ removed, spaces to -."""
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def _toc_html(toc) -> str:
    top = min(lv for lv, _, _ in toc)
    out, depth = [], 0
    for lv, text, a in toc:
        d = lv - top + 1
        while depth < d:
            out.append("<ul>")
            depth += 1
        while depth > d:
            out.append("</ul>")
            depth -= 1
        out.append(f"<li><a href='#{a}'>{html.escape(text)}</a></li>")
    out += ["</ul>"] * depth
    return "".join(out)


def _is_number(v) -> bool:
    """A number, or a string that reads as one ("12", "1e-9"): right-aligned in a table."""
    import numbers

    if isinstance(v, str):
        try:
            float(v)
        except ValueError:
            return False
        return v.strip().lower() not in ("nan", "inf", "-inf", "infinity")
    return isinstance(v, numbers.Number) and not isinstance(v, bool)


def numeric_columns(df: pd.DataFrame) -> list:
    """Columns whose every non-missing value is a number (booleans are not): right-aligned."""
    out = []
    for c in df.columns:
        vals = [v for v in df[c].tolist() if not (v is None or (isinstance(v, float) and v != v))]
        if vals and all(_is_number(v) for v in vals):
            out.append(c)
    return out


def _cell(v, ff) -> str:
    if v is None or (isinstance(v, float) and v != v):
        return ""
    if isinstance(v, float):
        return format(v, ff)
    return str(v)


def _html_table(df: pd.DataFrame, ff: str, caption: str, csv: str) -> str:
    """A table whose numeric columns (and, in a column mixing both, number cells) are right-aligned."""
    num = set(numeric_columns(df))
    cls = ["num" if c in num else "txt" for c in df.columns]
    head = "".join(f"<th class='{k}' scope='col'>{html.escape(str(c))}</th>" for c, k in zip(df.columns, cls))
    body = []
    for r in df.itertuples(index=False):
        body.append("<tr>" + "".join(f"<td class='{'num' if k == 'num' or _is_number(v) else 'txt'}'>"
                                     f"{html.escape(_cell(v, ff))}</td>" for v, k in zip(r, cls)) + "</tr>")
    cap = (f"<caption>{html.escape(caption)} (<code>{html.escape(csv)}</code>)</caption>" if caption else "")
    return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _md_table(df: pd.DataFrame, ff: str) -> str:
    """GitHub table; numeric columns right-aligned (``---:``), text columns left-aligned."""
    num = set(numeric_columns(df))
    cols = [str(c).replace("|", "/") for c in df.columns]
    align = ["---:" if c in num else ":---" for c in df.columns]
    rows = ["| " + " | ".join(cols) + " |", "|" + "|".join(align) + "|"]
    for r in df.itertuples(index=False):
        rows.append("| " + " | ".join(_cell(v, ff).replace("|", "/").replace("\n", " ") for v in r) + " |")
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
