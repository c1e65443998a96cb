"""One HTML page with every table and figure a grid has written (``results/report.html``)."""

from __future__ import annotations

import html
from pathlib import Path

from aegis.reproduce.budget import Context
from aegis.reproduce.targets import TARGETS
from aegis.trainers.common import atomic_write_text

STYLE = """body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 8px}
th{background:#eee}img{max-width:100%;border:1px solid #ddd}.paper{color:#555}"""


def md_table_to_html(text: str) -> str:
    """The markdown tables of ``text`` as HTML tables, other lines as paragraphs."""
    out, rows = [], []

    def flush() -> None:
        if rows:
            head, body = rows[0], [r for r in rows[1:] if not set("".join(r)) <= set("-: ")]
            out.append(
                "<table><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>"
            )
            out.extend(
                "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in body
            )
            out.append("</table>")
            rows.clear()

    for line in text.splitlines():
        if line.startswith("|"):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
        else:
            flush()
            if line.strip():
                out.append(f"<p>{html.escape(line)}</p>")
    flush()
    return "\n".join(out)


def write_report(ctx: Context) -> Path:
    """Gather ``ctx.out``'s tables (``*.md``) and figures (``*.png``, ``*.mp4``) by target."""
    out = ctx.out
    parts = [
        f"<!doctype html><html><head><meta charset='utf-8'><title>aegis results</title>"
        f"<style>{STYLE}</style></head><body><h1>aegis — the paper's evaluation on our "
        f"benchmark</h1>"
        f"<p>Budget <b>{html.escape(ctx.budget.name)}</b>, seeds {ctx.seeds}. Gaze data are "
        "<b>synthetic</b> (simulated observers) unless a real export was imported.</p>"
    ]
    for t in TARGETS.values():
        files = sorted(out.glob(f"{t.name}*"))
        if not files:
            continue
        parts.append(
            f"<h2 id='{t.name}'>{html.escape(t.name)}</h2><p>{html.escape(t.description)}</p>"
        )
        for f in files:
            if f.suffix == ".md":
                parts.append(md_table_to_html(f.read_text()))
            elif f.suffix == ".png":
                parts.append(f"<p><img src='{f.name}' alt='{html.escape(f.stem)}'></p>")
            elif f.suffix == ".mp4":
                parts.append(f"<p><video src='{f.name}' controls width='800'></video></p>")
        if t.paper:
            parts.append(f"<p class='paper'>{html.escape(t.paper)}</p>")
    parts.append("</body></html>")
    path = out / "report.html"
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, "\n".join(parts))
    return path
