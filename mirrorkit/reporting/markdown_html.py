"""HTML of the Markdown that mirrorkit writes (the report, the batch summary): headings,
paragraphs, lists, tables, code blocks and images, as one page with its style and no external
resource; an image may be replaced by its SVG, inline (``--html``).
"""

from __future__ import annotations

import html
import re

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


_IMAGE = re.compile(r"^!\[(?P<alt>[^\]]*)\]\((?P<src>[^)]+)\)$")
_CELL_SPLIT = re.compile(r"(?<!\\)\|")


_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")


def _inline(text: str) -> str:
    """Escaped text with Markdown's inline code, bold and links (``[text](href)``)."""
    parts = re.split(r"(`[^`]*`)", text)
    out = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) >= 2:
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
        else:
            escaped = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", html.escape(part.replace("\\|", "|")))
            out.append(_LINK.sub(r'<a href="\2">\1</a>', escaped))  # the href escaped with the text
    return "".join(out)


def _svg_element(svg: str) -> str:
    """The ``<svg>`` element of an SVG file (without the XML declaration and doctype)."""
    return svg[svg.index("<svg") :].strip()


def markdown_html(text: str, title: str, inline: dict[str, str] | None = None) -> str:
    """A complete HTML page of ``text``; an image whose path is a key of ``inline`` becomes that
    SVG (the text of an SVG file), inline."""
    inline = inline or {}
    body: list[str] = []
    lines = text.split("\n")
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith("```"):  # a code block, also one indented under a list item
            indent = len(line) - len(line.lstrip())
            end = next(
                (k for k in range(i + 1, len(lines)) if lines[k].lstrip().startswith("```")), len(lines)
            )
            code = [x[indent:] if x[:indent].isspace() else x for x in lines[i + 1 : end]]
            body.append("<pre><code>" + html.escape("\n".join(code)) + "</code></pre>")
            i = end + 1
            continue
        heading = re.match(r"^(#{1,6}) (.*)$", line)
        image = _IMAGE.match(line)
        if heading:
            level = len(heading.group(1))
            body.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
        elif image:
            src, alt = image.group("src"), image.group("alt")
            content = (
                _svg_element(inline[src])
                if src in inline
                else f'<img src="{html.escape(src)}" alt="{html.escape(alt)}"/>'
            )
            body.append(f"<figure>{content}</figure>")
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in _CELL_SPLIT.split(lines[i].strip())[1:-1]])
                i += 1
            head, rest = rows[0], [r for r in rows[1:] if not all(set(c) <= set("-: ") for c in r)]
            body.append(
                "<table><thead><tr>"
                + "".join(f"<th>{_inline(c)}</th>" for c in head)
                + "</tr></thead><tbody>"
                + "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rest)
                + "</tbody></table>"
            )
            continue
        elif line.startswith("- "):
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                items.append(f"<li>{_inline(lines[i][2:])}</li>")
                i += 1
            body.append("<ul>" + "".join(items) + "</ul>")
            continue
        elif line.strip():
            para = []
            while i < len(lines) and lines[i].strip() and not re.match(r"^(#|\||- |\s*```|!\[)", lines[i]):
                para.append(lines[i])
                i += 1
            body.append(f"<p>{_inline(' '.join(para))}</p>")
            continue
        i += 1
    return (
        '<!DOCTYPE html>\n<html xmlns="http://www.w3.org/1999/xhtml" lang="en">\n'
        '<head>\n<meta charset="utf-8"/>\n'
        f"<title>{html.escape(title)}</title>\n<style>{HTML_STYLE}</style>\n</head>\n<body>\n"
        + "\n".join(body)
        + "\n</body>\n</html>\n"
    )
