"""HTML of the Markdown that mirrorkit writes (the report, the batch summary), as one page with its
style and no external resource: CommonMark with tables, by ``markdown-it-py``; an image alone in its
paragraph becomes a figure, and one whose path is given may be replaced by its SVG, inline
(``--html``). The page is XHTML (well-formed XML, SVG inside).
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from typing import Any

HTML_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70rem; margin: 2rem auto; padding: 0 1rem;
       color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.5rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.2rem 0.5rem; text-align: left; }
th { background: #f3f3f3; }
code { background: #f3f3f3; padding: 0 0.2rem; }
pre { background: #f6f6f6; padding: 0.6rem; overflow-x: auto; font-size: 0.8rem; }
figure { margin: 1rem 0; }
figure svg { max-width: 100%; height: auto; }
"""


def _figures(state: Any) -> None:
    """A core rule: a paragraph that holds one image and nothing else is a ``<figure>``."""
    tokens = state.tokens
    for i in range(len(tokens) - 2):
        inline = tokens[i + 1]
        if (
            tokens[i].type == "paragraph_open"
            and inline.type == "inline"
            and [c.type for c in inline.children or ()] == ["image"]
        ):
            tokens[i].tag = tokens[i + 2].tag = "figure"


def _image(self: Any, tokens: Sequence[Any], idx: int, options: Any, env: dict[str, Any]) -> str:
    """An image: the SVG given for its path, inline (without the XML declaration and doctype), else
    ``<img/>``."""
    svg = env["inline"].get(tokens[idx].attrGet("src"))
    if svg is None:
        return str(self.image(tokens, idx, options, env))
    return str(svg[svg.index("<svg") :].strip())


def markdown_html(text: str, title: str, inline: dict[str, str] | None = None) -> str:
    """A complete HTML page of ``text``; an image whose path is a key of ``inline`` becomes that
    SVG (the text of an SVG file), inline."""
    from markdown_it import MarkdownIt  # markdown-it-py: imported when a page is written

    md = MarkdownIt("commonmark", {"xhtmlOut": True, "html": False}).enable("table")
    md.core.ruler.push("mirrorkit_figures", _figures)
    md.add_render_rule("image", _image)
    svgs = {md.normalizeLink(path): svg for path, svg in (inline or {}).items()}  # as links are kept
    return (
        '<!DOCTYPE html>\n<html xmlns="http://www.w3.org/1999/xhtml" lang="en">\n'
        '<head>\n<meta charset="utf-8"/>\n'
        f"<title>{html.escape(title)}</title>\n<style>{HTML_STYLE}</style>\n</head>\n<body>\n"
        + md.render(text, {"inline": svgs})
        + "</body>\n</html>\n"
    )
