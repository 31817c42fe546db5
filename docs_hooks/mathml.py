"""MkDocs hook: the maths of the pages (pymdownx.arithmatex, generic mode) rendered to MathML
at build time with latex2mathml, so the site shows its equations with no script and no
network (browsers render MathML natively). A formula latex2mathml cannot convert fails the
build with the page and the formula."""

from __future__ import annotations

import html
import re
from typing import Any

from latex2mathml.converter import convert

# arithmatex's generic output: \( ... \) in a span, \[ ... \] in a div.
_INLINE = re.compile(r'<span class="arithmatex">\\\((.*?)\\\)</span>', re.S)
_BLOCK = re.compile(r'<div class="arithmatex">\\\[(.*?)\\\]</div>', re.S)


# What latex2mathml passes through unconverted: an unknown command as an identifier, an
# alignment mark outside a table.
_UNCONVERTED = re.compile(r"<mi>(\\[A-Za-z]+|&amp;|&)</mi>")


def _mathml(match: re.Match[str], display: str, page: Any) -> str:
    latex = html.unescape(match.group(1))
    # latex2mathml knows align* (a table of rows and columns), not amsmath's aligned.
    source = re.sub(r"\\(begin|end)\{aligned\}", r"\\\1{align*}", latex)
    try:
        mathml = convert(source, display=display)
    except Exception as exc:  # latex2mathml raises several kinds; name the formula
        raise ValueError(f"{page.file.src_path}: cannot render {latex!r}: {exc}") from exc
    bad = _UNCONVERTED.search(mathml)
    if bad:
        raise ValueError(f"{page.file.src_path}: {bad.group(1)!r} not rendered in {latex!r}")
    return mathml


def on_page_content(html_text: str, page: Any, **_: Any) -> str:
    html_text = _BLOCK.sub(lambda m: _mathml(m, "block", page), html_text)
    return _INLINE.sub(lambda m: _mathml(m, "inline", page), html_text)
