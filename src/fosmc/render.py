"""The report renderer: blocks (headings, paragraphs, lists, tables, figures, appendices) to Markdown and HTML.

A report is built once as a list of :class:`Block` and rendered twice: to Markdown (figures
linked) and to self-contained HTML (figures embedded as base64, inline CSS, no external
resources), so both say exactly the same thing. :func:`parse_markdown` reads back the subset
of Markdown the blocks can hold, so a section written as Markdown renders the same way.
What a report says lives with its study (``fosmc/experiments/reproduction/report.py`` for
the reproduction); this module knows no study.

Inline markup inside block text: ``**bold**``, ```code```, ``[text](href)``, ``*emphasis*``.
"""

from __future__ import annotations

import base64
import html
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

__all__ = ["Block", "H", "P", "UL", "T", "FIG", "NOTE", "DETAILS", "LINK", "num", "pct", "secs", "parse_markdown",
           "render_markdown", "render_html"]


# ============================================================================ numbers
def num(x: Any, digits: int = 4) -> str:
    """A number for a table: ``digits`` significant digits; NaN → "—", inf → "∞"."""
    if x is None or isinstance(x, str):
        x = float("nan") if x in (None, "NaN") else float(x)
    x = float(x)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x != 0 and (abs(x) >= 10 ** (digits + 2) or abs(x) < 1e-4):
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def pct(x: Any) -> str:
    """A fraction as a percentage, three significant digits; NaN → "—"."""
    x = float("nan") if x is None or x == "NaN" else float(x)
    return "—" if math.isnan(x) else f"{100 * x:.3g} %"


def secs(x: Any) -> str:
    """A duration for a table: one decimal and "s"; NaN → "—"."""
    x = float("nan") if x is None or x == "NaN" else float(x)
    return "—" if math.isnan(x) else f"{x:.1f} s"


# ============================================================================ blocks
@dataclass
class Block:
    """One piece of the report: ``kind`` in h, p, ul, table, figure, note."""

    kind: str
    text: str = ""
    level: int = 2
    items: list = field(default_factory=list)
    headers: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    src: str = ""
    children: list = field(default_factory=list)
    alt: str = ""  # a figure's alternative text (its caption is ``text``)


def H(level: int, text: str) -> Block:
    return Block("h", text, level=level)


def P(text: str) -> Block:
    return Block("p", text)


def UL(items: Sequence[str]) -> Block:
    return Block("ul", items=list(items))


def T(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> Block:
    return Block("table", headers=list(headers), rows=[[str(c) for c in r] for r in rows])


def FIG(src: str, caption: str, alt: str | None = None) -> Block:
    """A figure: ``src`` relative to the report's folder, shown with ``caption`` once."""
    return Block("figure", caption, src=src, alt=caption if alt is None else alt)


def NOTE(text: str) -> Block:
    return Block("note", text)


def DETAILS(summary: str, children: Sequence[Block]) -> Block:
    """A collapsible part: ``<details>`` in HTML, a heading and its blocks in Markdown."""
    return Block("details", summary, children=list(children))


def LINK(text: str) -> Block:
    """A paragraph that is a link list (kept apart so the tests and readers find it)."""
    return Block("p", text)


# ============================================================================ Markdown in
_TABLE_RULE = re.compile(r"^\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_IMAGE = re.compile(r"^!\[([^\]]*)\]\(([^)\s]+)\)\s*$")


def _cells(line: str) -> list[str]:
    line = line.strip()
    if line.startswith("|"):
        line = line[1:]
    if line.endswith("|") and not line.endswith("\\|"):
        line = line[:-1]
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)]


def parse_markdown(text: str) -> list[Block]:
    """Blocks from the Markdown subset of report sections.

    Reads ATX headings (``#`` … ``######``), paragraphs (consecutive lines joined), ``-`` or
    ``*`` list items (a line indented under an item continues it), pipe tables with a
    ``---`` rule, ``>`` notes, and a line that is only an image ``![alt](file.png)`` (a
    figure; a paragraph right after it that is all emphasis, ``*…*``, is its caption, else
    the alt text is). Inline markup is left to the renderers. Anything else is a paragraph.
    """
    blocks: list[Block] = []
    lines = text.replace("\r\n", "\n").split("\n")
    i, para = 0, []

    def flush() -> None:
        if para:
            blocks.append(P(" ".join(x.strip() for x in para)))
            para.clear()

    while i < len(lines):
        line = lines[i]
        stripped = line.strip()
        if not stripped:
            flush()
            i += 1
            continue
        heading = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", stripped)
        if heading:
            flush()
            blocks.append(H(len(heading.group(1)), heading.group(2)))
            i += 1
            continue
        image = _IMAGE.match(stripped)
        if image:
            flush()
            i += 1
            j = i
            while j < len(lines) and not lines[j].strip():
                j += 1
            k = j
            while k < len(lines) and lines[k].strip() and not _IMAGE.match(lines[k].strip()):
                k += 1
            caption = " ".join(x.strip() for x in lines[j:k])
            if k > j and re.fullmatch(r"\*[^*].*[^*]\*|\*[^*]\*", caption):
                blocks.append(FIG(image.group(2), caption[1:-1], alt=image.group(1)))
                i = k
            else:
                blocks.append(FIG(image.group(2), image.group(1)))
            continue
        if stripped.startswith("|") and i + 1 < len(lines) and _TABLE_RULE.match(lines[i + 1].strip()):
            flush()
            headers = _cells(stripped)
            rows = []
            i += 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            blocks.append(T(headers, rows))
            continue
        if stripped.startswith(">"):
            flush()
            quoted = []
            while i < len(lines) and lines[i].strip().startswith(">"):
                quoted.append(lines[i].strip()[1:].strip())
                i += 1
            blocks.append(NOTE(" ".join(q for q in quoted if q)))
            continue
        if re.match(r"^[-*]\s+", stripped):
            flush()
            items: list[str] = []
            while i < len(lines):
                current = lines[i]
                if re.match(r"^\s*[-*]\s+", current) and not current.startswith((" " * 2, "\t")):
                    items.append(re.sub(r"^\s*[-*]\s+", "", current).strip())
                elif current.startswith((" ", "\t")) and current.strip() and items:
                    items[-1] += " " + current.strip()
                else:
                    break
                i += 1
            blocks.append(UL(items))
            continue
        para.append(line)
        i += 1
    flush()
    return blocks


# ============================================================================ rendering
def _md_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown(blocks: Sequence[Block]) -> str:
    """GitHub-flavoured Markdown; figures as relative image links."""
    out: list[str] = []
    for b in blocks:
        if b.kind == "h":
            out.append("#" * b.level + " " + b.text)
        elif b.kind == "p":
            out.append(b.text)
        elif b.kind == "note":
            out.append("> " + b.text.replace("\n", "\n> "))
        elif b.kind == "ul":
            out.append("\n".join(f"- {item}" for item in b.items))
        elif b.kind == "table":
            lines = ["| " + " | ".join(_md_cell(h) for h in b.headers) + " |",
                     "|" + "|".join("---" for _ in b.headers) + "|"]
            lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in b.rows]
            out.append("\n".join(lines))
        elif b.kind == "figure":
            out.append(f"![{b.alt or b.text}]({b.src})\n\n*{b.text}*")
        elif b.kind == "details":
            out.append(f"## {b.text}")
            out.append(render_markdown(b.children).rstrip("\n"))
        else:  # pragma: no cover
            raise ValueError(f"unknown block kind {b.kind!r}")
    return "\n\n".join(out) + "\n"


_INLINE = [
    (re.compile(r"\*\*(.+?)\*\*"), r"<strong>\1</strong>"),
    (re.compile(r"`([^`]+)`"), r"<code>\1</code>"),
    (re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)"), r'<a href="\2">\1</a>'),
    (re.compile(r"(?<![\w*])\*([^*\s][^*]*?)\*(?![\w*])"), r"<em>\1</em>"),
]


def _inline(text: str) -> str:
    s = html.escape(text, quote=False)
    for pattern, repl in _INLINE:
        s = pattern.sub(repl, s)
    return s


_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;
line-height:1.5;color:#1b1b1b}
h1{font-size:1.6rem;border-bottom:2px solid #ddd;padding-bottom:.3rem}h2{font-size:1.3rem;margin-top:2rem;
border-bottom:1px solid #eee}h3{font-size:1.1rem}
table{border-collapse:collapse;margin:.8rem 0;font-size:.9rem}th,td{border:1px solid #ccc;padding:.25rem .5rem;
text-align:left;vertical-align:top}th{background:#f3f3f3}tr:nth-child(even) td{background:#fafafa}
code{background:#f2f2f2;padding:0 .2rem;border-radius:3px;font-size:.9em}
blockquote{border-left:4px solid #d9822b;background:#fff7ee;margin:1rem 0;padding:.5rem 1rem}
figure{margin:1rem 0}figure img{max-width:100%;border:1px solid #eee}figcaption{font-style:italic;font-size:.9rem}
details{margin:2rem 0;border:1px solid #ddd;border-radius:4px;padding:.3rem .8rem}
summary{font-size:1.3rem;font-weight:600;cursor:pointer;padding:.3rem 0}
"""


_MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml"}


def _html_blocks(blocks: Sequence[Block], folder: Path) -> list[str]:
    out = []
    for b in blocks:
        if b.kind == "h":
            out.append(f"<h{b.level}>{_inline(b.text)}</h{b.level}>")
        elif b.kind == "p":
            out.append(f"<p>{_inline(b.text)}</p>")
        elif b.kind == "note":
            out.append(f"<blockquote>{_inline(b.text)}</blockquote>")
        elif b.kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b.items) + "</ul>")
        elif b.kind == "table":
            head = "".join(f"<th>{_inline(h)}</th>" for h in b.headers)
            body = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>" for row in b.rows)
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif b.kind == "figure":
            path = folder / b.src
            mime = _MIME.get(path.suffix.lower())
            if path.is_file() and mime:
                data = base64.b64encode(path.read_bytes()).decode("ascii")
                img = f'<img alt="{html.escape(b.alt or b.text)}" src="data:{mime};base64,{data}">'
            else:
                img = f"<p>(figure {html.escape(b.src)} missing)</p>"
            out.append(f"<figure>{img}<figcaption>{_inline(b.text)}</figcaption></figure>")
        elif b.kind == "details":
            out.append(f"<details><summary>{_inline(b.text)}</summary>")
            out += _html_blocks(b.children, folder)
            out.append("</details>")
    return out


def render_html(blocks: Sequence[Block], folder: Path, title: str) -> str:
    """A self-contained HTML page: inline CSS, figures embedded as base64 data URIs."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    out += _html_blocks(blocks, Path(folder))
    out.append("</body></html>")
    return "\n".join(out) + "\n"


# ============================================================================ Table 1
