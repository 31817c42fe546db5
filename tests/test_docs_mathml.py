"""The docs site's maths hook (docs_hooks/mathml.py): arithmatex's output becomes MathML,
aligned rows a table, and a formula it cannot render fails the build with page and formula.
Needs the docs extra (latex2mathml): `make docs` runs it."""

from __future__ import annotations

import importlib.util
from types import ModuleType, SimpleNamespace

import pytest

from conftest import REPO

pytest.importorskip("latex2mathml")


def hook() -> ModuleType:
    spec = importlib.util.spec_from_file_location("mathml_hook", REPO / "docs_hooks" / "mathml.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


PAGE = SimpleNamespace(file=SimpleNamespace(src_path="explanation/method.md"))


def test_inline_and_display_maths_become_mathml() -> None:
    html = ('<p>with <span class="arithmatex">\\(F_{yi} &lt; \\tfrac12 m\\)</span></p>'
            '<div class="arithmatex">\\[\\begin{aligned} a &amp;= b,\\\\ c &amp;= d'
            '\\end{aligned}\\]</div>')
    out = hook().on_page_content(html, page=PAGE)
    assert "arithmatex" not in out
    assert out.count("<math") == 2
    assert 'display="inline"' in out and 'display="block"' in out
    assert "<mo>&#x0003C;</mo>" in out  # the entity unescaped, then set as an operator
    assert out.count("<mtr>") == 2 and "<mi>&amp;</mi>" not in out and "<mi>&</mi>" not in out


@pytest.mark.parametrize("latex", ["\\foo{x}", "a & b"])
def test_a_formula_it_cannot_render_fails_with_page_and_formula(latex: str) -> None:
    html = f'<span class="arithmatex">\\({latex}\\)</span>'.replace("&", "&amp;")
    with pytest.raises(ValueError, match=r"explanation/method\.md") as info:
        hook().on_page_content(html, page=PAGE)
    assert latex in str(info.value)
