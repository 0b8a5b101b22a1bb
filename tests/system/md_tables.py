"""The cells of the GFM tables of a Markdown document, as markdown-it-py parses them."""

from __future__ import annotations

from markdown_it import MarkdownIt


def md_tables(text: str) -> list[tuple[int, list[int]]]:
    """(header cells, data cells per row) of every table of a GFM document."""
    tables, cur, in_head = [], None, False
    for tok in MarkdownIt("commonmark").enable("table").parse(text):
        if tok.type == "table_open":
            cur = [0, []]
        elif tok.type in ("thead_open", "thead_close"):
            in_head = tok.type == "thead_open"
        elif tok.type == "tr_open" and not in_head:
            cur[1].append(0)
        elif tok.type == "th_open":
            cur[0] += 1
        elif tok.type == "td_open":
            cur[1][-1] += 1
        elif tok.type == "table_close":
            tables.append((cur[0], cur[1]))
    return tables
