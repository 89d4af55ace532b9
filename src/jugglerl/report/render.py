"""Write the report: one self-contained HTML page (images inlined as data URIs, the 3-D viewer in an
``iframe srcdoc``) and a Markdown twin whose images and viewer pages are files next to it."""

from __future__ import annotations

import base64
import html
import json
import re
import shutil
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path

from jugglerl.report.runner import ExperimentOutcome

CSS = """
body { font: 14px/1.45 system-ui, sans-serif; color: #222; max-width: 1180px; margin: 0 auto; padding: 16px 24px; }
h1 { font-size: 24px; } h2 { font-size: 19px; margin-top: 34px; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 8px 0 14px; font-size: 13px; }
th, td { border: 1px solid #d6d6d6; padding: 3px 8px; text-align: left; vertical-align: top; }
th { background: #f2f4f6; } td.paper, th.paper { background: #fbf7ea; }
code, pre { font: 12px ui-monospace, monospace; background: #f4f4f4; }
pre { padding: 6px 8px; white-space: pre-wrap; }
.meta { color: #666; font-size: 12px; } .warn { background: #fff3cd; padding: 8px 12px; border: 1px solid #e6d28a; }
.missing { color: #8a6d00; } .error { color: #b00020; }
img { max-width: min(100%, 820px); border: 1px solid #eee; }
iframe { width: 100%; height: 620px; border: 1px solid #ccc; }
"""


def _inline(text: str) -> str:
    """Escaped text with Markdown `code` spans as <code>."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text))


def _md_cell(x: object) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def _table_html(t: dict) -> str:
    cols = t["columns"]
    paper = [c.startswith("paper") for c in cols]
    head = "".join(f'<th{" class=paper" if p else ""}>{html.escape(c)}</th>' for c, p in zip(cols, paper, strict=True))
    body = "".join("<tr>" + "".join(f'<td{" class=paper" if p else ""}>{html.escape(str(v))}</td>'
                                    for v, p in zip(row, paper, strict=False)) + "</tr>" for row in t["rows"])
    title = f"<h3>{html.escape(t['title'])}</h3>" if t.get("title") else ""
    note = f"<p class=meta>{html.escape(t['note'])}</p>" if t.get("note") else ""
    return f"{title}<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}"


def _table_md(t: dict) -> str:
    lines = [f"**{t['title']}**", ""] if t.get("title") else []
    lines.append("| " + " | ".join(_md_cell(c) for c in t["columns"]) + " |")
    lines.append("|" + "---|" * len(t["columns"]))
    lines += ["| " + " | ".join(_md_cell(v) for v in row) + " |" for row in t["rows"]]
    if t.get("note"):
        lines += ["", t["note"]]
    return "\n".join(lines) + "\n"


def markdown_table_to_html(text: str) -> str:
    """A command's own Markdown (pipe tables and paragraphs) as HTML; anything else in a <pre>."""
    out, rows = [], []

    def flush() -> None:
        if rows:
            body = [r for r in rows if not re.match(r"^\|[-:| ]+\|$", r.strip())]  # drop the |---| line
            cells = [[c.strip() for c in r.strip().strip("|").split("|")] for r in body]
            if cells:
                out.append(_table_html({"columns": cells[0], "rows": cells[1:]}))
            rows.clear()

    for line in text.splitlines():
        if line.strip().startswith("|"):
            rows.append(line)
            continue
        flush()
        if line.strip().startswith("#"):  # a command's own heading: bold text under ours
            out.append(f"<p><b>{_inline(line.strip().lstrip('#').strip())}</b></p>")
        elif line.strip():
            out.append(f"<p>{_inline(line)}</p>")
    flush()
    return "\n".join(out)


def _data_uri(path: Path) -> str:
    mime = {".png": "image/png", ".jpg": "image/jpeg", ".svg": "image/svg+xml", ".gif": "image/gif"}.get(
        path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode()}"


def _status(o: ExperimentOutcome) -> str:
    meta = o.result.get("_meta", {})
    how = "cached result" if o.cached else "computed now"
    return f"{how}, {o.seconds:.1f} s, {meta.get('date', '')}, cache key {meta.get('key', '—')}"


def write_report(outcomes: Sequence[ExperimentOutcome], out: Path, quick: bool,
                 header: dict[str, str]) -> tuple[Path, Path]:
    """Write OUT/report.html, OUT/report.md (+ OUT/assets/ for the Markdown twin) and OUT/report.json."""
    out.mkdir(parents=True, exist_ok=True)
    assets = out / "assets"
    if assets.exists():
        shutil.rmtree(assets)
    assets.mkdir()
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    title = "jugglerl report" + (" (quick)" if quick else "")
    h = [f"<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>{title}</title><style>{CSS}</style></head>"
         f"<body><h1>{title}</h1>"]
    md = [f"# {title}", ""]
    info = {"written": date, **header}
    h.append("<p class=meta>" + " · ".join(f"{html.escape(k)}: {html.escape(v)}" for k, v in info.items()) + "</p>")
    md += [" · ".join(f"{k}: {v}" for k, v in info.items()), ""]
    if quick:
        warn = ("--quick: tiny budgets (a few short episodes, one repeat) to check that every experiment runs; "
                "these numbers are not results. Run `jugglerl report` for the real ones.")
        h.append(f"<p class=warn>{html.escape(warn)}</p>")
        md += [f"> **{warn}**", ""]
    h.append("<ul>" + "".join(f'<li><a href="#{o.experiment.name}">{html.escape(o.experiment.title)}</a></li>'
                              for o in outcomes) + "</ul>")
    md += [f"- [{o.experiment.title}](#{o.experiment.name})" for o in outcomes] + [""]
    for o in outcomes:
        e, r = o.experiment, o.result
        h.append(f'<h2 id="{e.name}">{html.escape(e.title)}</h2>')
        md += [f'<a id="{e.name}"></a>', f"## {e.title}", ""]
        if e.description:
            h.append(f"<p>{_inline(e.description)}</p>")
            md += [e.description, ""]
        if "missing" in r:
            h.append(f"<p class=missing>Not in this report: {_inline(r['missing'])}</p>")
            md += [f"*Not in this report: {r['missing']}*", ""]
            continue
        if "error" in r:
            h.append(f"<p class=error>Failed: {html.escape(r['error'])}</p>")
            md += [f"**Failed:** {r['error']}", ""]
            continue
        if r.get("summary"):
            h.append(f"<p>{_inline(r['summary'])}</p>")
            md += [r["summary"], ""]
        seed = "" if r.get("seed") is None else f" (seed {r['seed']})"
        h.append(f"<p class=meta>command{seed}: <code>{html.escape(r.get('command', ''))}</code><br>{_status(o)}</p>")
        md += [f"Command{seed}: `{r.get('command', '')}`  ", f"<sub>{_status(o)}</sub>", ""]
        for t in r.get("tables", []):
            h.append(_table_html(t))
            md.append(_table_md(t))
        if r.get("markdown"):
            h.append(markdown_table_to_html(r["markdown"]))
            md += [re.sub(r"^#+\s*(.+)$", r"**\1**", r["markdown"], flags=re.M), ""]
        for f in r.get("figures", []):
            src = o.folder / f["file"]
            if not src.is_file():
                h.append(f"<p class=error>missing figure {html.escape(f['file'])}</p>")
                continue
            copy = assets / f"{e.name}-{f['file']}"
            shutil.copyfile(src, copy)
            h.append(f'<figure><img alt="{html.escape(f["title"])}" src="{_data_uri(src)}">'
                     f"<figcaption>{html.escape(f['title'])}</figcaption></figure>")
            md += [f"![{f['title']}](assets/{copy.name})", ""]
        if r.get("viewer"):
            src = o.folder / r["viewer"]["file"]
            if src.is_file():
                copy = assets / f"{e.name}-{r['viewer']['file']}"
                shutil.copyfile(src, copy)
                doc = html.escape(src.read_text(encoding="utf-8"), quote=True)
                h.append(f"<h3>{html.escape(r['viewer']['title'])}</h3>"
                         f'<iframe class=viewer title="3-D replay" srcdoc="{doc}"></iframe>'
                         f'<p class=meta>Also as its own page: assets/{copy.name}</p>')
                md += [f"**{r['viewer']['title']}**: open [assets/{copy.name}](assets/{copy.name}) in a browser "
                       "(3-D replay, works offline).", ""]
    h.append("</body></html>")
    html_path, md_path = out / "report.html", out / "report.md"
    html_path.write_text("\n".join(h), encoding="utf-8")
    md_path.write_text("\n".join(md) + "\n", encoding="utf-8")
    (out / "report.json").write_text(json.dumps({o.experiment.name: o.result for o in outcomes}, indent=2,
                                                default=float) + "\n")
    return html_path, md_path
