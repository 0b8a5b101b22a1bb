"""The report's self-contained HTML page, from its Markdown."""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

__all__ = ["html_page"]


def _split_row(line: str) -> list[str]:
    """Cells of a GFM table row: split at unescaped ``|``, then unescape."""
    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith("\\|") else inner
    cells = re.split(r"(?<!\\)\|", inner)
    return [c.strip().replace("\\|", "|").replace("\\\\", "\\") for c in cells]


def _inline(text: str) -> str:
    """HTML of a line: escaped, ``**bold**`` and ``*em*`` marked up."""
    import re

    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", t)
    return re.sub(r"(?<![\w*])\*([^*\s][^*]*?)\*(?![\w*])", r"<em>\1</em>", t)


def html_page(markdown_text: str, out: Path) -> str:
    """A self-contained HTML page from the report's Markdown (figures embedded).

    Tables: the first row a header (``<th>``), the delimiter row dropped, cells split at
    unescaped ``|`` as GFM does; ``- `` lines a list.
    """
    import html

    body = []
    block = None                  # "table" or "ul" while one is open
    head = False
    for line in markdown_text.splitlines():
        img = re.match(r"!\[(.*)\]\((.*)\)", line)
        kind = "table" if line.startswith("|") else "ul" if line.startswith("- ") else None
        if block and kind != block:
            body.append(f"</{'tbody></table' if block == 'table' else 'ul'}>")
            block = None
        if kind == "table":
            cells = _split_row(line)
            if all(re.fullmatch(r":?-+:?", c) for c in cells):
                body.append("</thead><tbody>")
                head = False
                continue
            if block is None:
                body.append("<table><thead>")
                block, head = "table", True
            tag = "th" if head else "td"
            body.append("<tr>" + "".join(f"<{tag}>{_inline(c)}</{tag}>" for c in cells)
                        + "</tr>")
            continue
        if kind == "ul":
            if block is None:
                body.append("<ul>")
                block = "ul"
            body.append(f"<li>{_inline(line[2:])}</li>")
            continue
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif img:
            data = base64.b64encode((out / img.group(2)).read_bytes()).decode()
            body.append(f'<p><img alt="{html.escape(img.group(1))}" '
                        f'src="data:image/png;base64,{data}" style="max-width:100%"></p>')
        elif line.strip():
            body.append(f"<p>{_inline(line)}</p>")
    if block:
        body.append(f"</{'tbody></table' if block == 'table' else 'ul'}>")
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto}"
             "table{border-collapse:collapse}td,th{border:1px solid #999;padding:2px 6px}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>etadesign report</title>"
            f"<style>{style}</style></head><body>{''.join(body)}</body></html>\n")
