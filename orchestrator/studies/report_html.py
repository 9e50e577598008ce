"""report.md as one HTML file with its figures inline (``paper`` writes both).

``markdown_to_html(path)`` converts a markdown report with the ``markdown`` package (its
``tables`` extension) and embeds every PNG or SVG figure it links as a base64 ``data:`` URI,
so the HTML file is complete on its own (it can be mailed or opened anywhere); a figure in
another format (PDF) stays a relative link. ``write_html`` writes it next to the report.
"""
from __future__ import annotations

import base64
import html
import os
import re
from pathlib import Path

__all__ = ["MIME", "markdown_to_html", "write_html"]

#: figure formats embedded inline, by suffix
MIME = {".png": "image/png", ".svg": "image/svg+xml"}

_STYLE = """body { font-family: sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em; line-height: 1.4; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: left; }
th { background: #eee; }
img { max-width: 100%; border: 1px solid #ddd; }
blockquote { border-left: 4px solid #c60; margin-left: 0; padding-left: 1em; background: #fff6ee; }
code { background: #f4f4f4; padding: 0 0.2em; }"""


def markdown_to_html(path: str | os.PathLike, title: str | None = None) -> str:
    """The HTML of a markdown file, its PNG and SVG images embedded.

    Parameters
    ----------
    path : str or os.PathLike
        The markdown file; image links are relative to its folder.
    title : str, optional
        The page title (default: the file's first ``# `` heading, else its name).

    Returns
    -------
    str
        A complete HTML document.
    """
    import markdown

    path = Path(path)
    text = path.read_text()
    if title is None:
        heading = next((line[2:].strip() for line in text.splitlines() if line.startswith("# ")), path.stem)
        title = heading
    body = markdown.markdown(text, extensions=["tables"])

    def embed(match: re.Match) -> str:
        source = html.unescape(match.group(2))
        file = (path.parent / source)
        mime = MIME.get(file.suffix.lower())
        if mime is None or not file.is_file():
            return match.group(0)
        data = base64.b64encode(file.read_bytes()).decode("ascii")
        return f'{match.group(1)}"data:{mime};base64,{data}"'

    body = re.sub(r'(<img[^>]*?\bsrc=)"([^"]+)"', embed, body)
    return (f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>\n{_STYLE}\n</style>\n</head>\n<body>\n{body}\n</body>\n</html>\n")


def write_html(path: str | os.PathLike) -> Path:
    """Write ``<report>.html`` next to the markdown report ``path``, atomically.

    Parameters
    ----------
    path : str or os.PathLike
        The markdown report (``report.md``).

    Returns
    -------
    pathlib.Path
        The HTML file written.
    """
    from ..core.atomic import write_text

    path = Path(path)
    target = path.with_suffix(".html")
    write_text(target, markdown_to_html(path))
    return target
