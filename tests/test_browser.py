"""The HTML report in a real browser: Debian's Chromium, headless (``--dump-dom``).

A checker script is put at the top of a copy of the page (a ``<base>`` keeps its relative links
pointing at the report's folder); it records every console error and every failed resource load,
and after the page's ``load`` event writes what it measured into the DOM, which Chromium dumps:
whether every image decoded, every table has a header and rows and takes up space, every section
heading renders, every internal link finds its target, and how each table cell is aligned.
Chromium is installed by ``scripts/setup.sh`` (``apt-get install chromium`` when missing); a
missing browser fails these tests.
"""
import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--virtual-time-budget=10000", "--enable-logging=stderr", "--v=0"]

PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  var t = e.target;
  window.__errors.push(t && t !== window ? 'failed to load ' + (t.src || t.href || t.tagName) : String(e.message));
}, true);
window.addEventListener('unhandledrejection', function (e) { window.__errors.push('unhandled: ' + e.reason); });
(function () { var ce = console.error; console.error = function () {
  window.__errors.push('console.error: ' + Array.prototype.join.call(arguments, ' ')); ce.apply(console, arguments); }; })();
window.addEventListener('load', function () {
  var r = {errors: window.__errors, images: [], tables: [], headings: [], links: [], files: []};
  Array.prototype.forEach.call(document.images, function (im) {
    r.images.push({alt: im.alt, ok: im.complete && im.naturalWidth > 0, w: im.naturalWidth, h: im.naturalHeight,
                   shown: im.getBoundingClientRect().height > 0});
  });
  Array.prototype.forEach.call(document.querySelectorAll('table'), function (t) {
    var heads = t.querySelectorAll('thead th'), rows = t.querySelectorAll('tbody tr'), cells = [];
    Array.prototype.forEach.call(rows, function (tr) {
      Array.prototype.forEach.call(tr.children, function (td, j) {
        cells.push([j, td.className, getComputedStyle(td).textAlign, td.textContent]);
      });
    });
    r.tables.push({heads: Array.prototype.map.call(heads, function (h) { return h.textContent; }),
                   rows: rows.length, height: t.getBoundingClientRect().height, cells: cells});
  });
  Array.prototype.forEach.call(document.querySelectorAll('h1, h2, h3, h4'), function (h) {
    r.headings.push({tag: h.tagName, id: h.id, text: h.textContent, height: h.getBoundingClientRect().height});
  });
  Array.prototype.forEach.call(document.querySelectorAll('a[href]'), function (a) {
    var href = a.getAttribute('href');
    if (href.charAt(0) === '#') {
      r.links.push({href: href, target: !!document.getElementById(decodeURIComponent(href.slice(1)))});
    } else if (!/^[a-z]+:/i.test(href)) { r.files.push(href); }
  });
  r.toc = document.querySelectorAll('nav#contents a').length;
  var pre = document.createElement('pre'); pre.id = '__neuromap_check';
  pre.textContent = JSON.stringify(r); document.body.appendChild(pre);
});
</script>"""


def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "Chromium is not installed (scripts/setup.sh installs Debian's chromium package)"
    return exe


def check_page(html_path: Path) -> dict:
    """Open a probed copy of ``html_path`` in headless Chromium; return what the probe measured
    plus Chromium's own console lines (``console``)."""
    html_path = Path(html_path).resolve()
    text = html_path.read_text(encoding="utf-8")
    base = f"<base href='{html_path.parent.as_uri()}/'>"
    m = re.search(r"<head[^>]*>", text, re.I)
    probed = text[:m.end()] + base + PROBE + text[m.end():] if m else base + PROBE + text
    with tempfile.TemporaryDirectory(prefix="neuromap-browser-") as tmp:
        page = Path(tmp) / "page.html"
        page.write_text(probed, encoding="utf-8")
        res = subprocess.run([chromium(), *FLAGS, f"--user-data-dir={tmp}/profile", "--dump-dom", page.as_uri()],
                             capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    m = re.search(r"<pre id=\"__neuromap_check\">(.*?)</pre>", res.stdout, re.S)
    assert m, "the page's load event never came (no probe output in the dumped DOM)"
    import html as _html

    out = json.loads(_html.unescape(m.group(1)))
    out["console"] = [ln for ln in res.stderr.splitlines() if "CONSOLE" in ln]
    return out


def problems(r: dict, html_path: Path, *, layout: bool = True) -> list:
    """Every way the page fails to render as it should (empty: it renders)."""
    bad = [f"error: {e}" for e in r["errors"]]
    bad += [f"console: {c}" for c in r["console"] if "Uncaught" in c or "rror" in c]
    bad += [f"image {i['alt']!r} did not load" for i in r["images"] if not i["ok"] or not i["shown"]]
    for k, t in enumerate(r["tables"]):
        if not t["heads"] or t["rows"] < 1 or t["height"] <= 0:
            bad.append(f"table {k} ({t['heads'][:3]}) is empty or not rendered")
    bad += [f"heading {h['text']!r} not rendered" for h in r["headings"] if h["height"] <= 0 or not h["text"].strip()]
    bad += [f"internal link {ln['href']} has no target" for ln in r["links"] if not ln["target"]]
    bad += [f"linked file {f} is missing" for f in r["files"] if not (html_path.parent / f).exists()]
    if layout:
        sections = [h for h in r["headings"] if h["tag"] in ("H2", "H3") and h["id"]]
        if sections and r["toc"] != len(sections):
            bad.append(f"table of contents has {r['toc']} links for {len(sections)} sections")
        for k, t in enumerate(r["tables"]):
            for j, cls, align, txt in t["cells"]:
                want = {"num": "right", "txt": "left"}.get(cls)
                if want is None:
                    bad.append(f"table {k} column {j}: cell {txt!r} is neither a number nor a text column")
                elif align != want:
                    bad.append(f"table {k} column {j}: {cls} cell {txt!r} aligned {align}")
                elif cls == "txt" and _looks_numeric(txt):
                    bad.append(f"table {k} column {j}: number {txt!r} in a text column")
    return bad


def _looks_numeric(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def small_report(out: Path, *, broken: bool = False) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from neuromap.report.page import Report

    rep = Report("browser check", out)
    rep.text("A small report: two sections, a table with text and number columns, a figure.")
    rep.heading("Numbers")
    rep.table("mixed", pd.DataFrame({"backend": ["numpy", "lava"], "spikes": [12, 11],
                                     "latency (s)": [0.08, np.nan], "energy per movement (nJ)": [16.0, 27.1]}),
              "a table with a missing value")
    rep.heading("Figure", 3)
    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1], [1, 0])
    fig.savefig(rep.figure_path("line"), dpi=50)
    plt.close(fig)
    rep.figure("line", "a line")
    path = rep.write("report") / "report.html"
    if broken:  # a page with every kind of fault the checker must catch
        t = path.read_text()
        t = t.replace("data:image/png;base64,", "data:image/png;base64,AAAA", 1)
        t = t.replace("</body>", "<a href='#nowhere'>x</a><a href='figures/none.png'>y</a>"
                                 "<script>console.error('deliberate')</script></body>")
        t = t.replace("class='num'>12<", "class='txt'>12<", 1)
        path.write_text(t)
    return path


def test_small_report_renders_in_chromium(tmp_path):
    path = small_report(tmp_path / "rep")
    r = check_page(path)
    assert problems(r, path) == []
    assert len(r["images"]) == 1 and r["images"][0]["w"] > 0
    assert len(r["tables"]) == 1 and r["tables"][0]["rows"] == 2
    assert r["toc"] == 2 and {ln["href"] for ln in r["links"]} >= {"#numbers", "#figure"}
    aligns = {(j, a) for j, _, a, _ in r["tables"][0]["cells"]}
    assert aligns == {(0, "left"), (1, "right"), (2, "right"), (3, "right")}
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "- [Numbers](#numbers)" in md and "|:---|---:|---:|---:|" in md


def test_the_checker_catches_a_broken_page(tmp_path):
    path = small_report(tmp_path / "rep", broken=True)
    found = "\n".join(problems(check_page(path), path))
    for fragment in ("did not load", "#nowhere has no target", "figures/none.png is missing", "deliberate",
                     "number '12' in a text column"):
        assert fragment in found, found


def test_committed_demo_report_renders_in_chromium():
    path = ROOT / "reports" / "report.html"
    r = check_page(path)
    # layout (contents, alignment) is checked once the committed report comes from this page.py
    assert problems(r, path, layout="id='contents'" in path.read_text()) == []
    assert len(r["images"]) >= 10 and len(r["tables"]) >= 10 and len(r["headings"]) >= 6
