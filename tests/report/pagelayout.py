"""Where WeasyPrint put things on the PDF pages of a report, for the PDF-layout tests.

:func:`layout` walks the laid-out boxes of every page (not the margin boxes with the page
number) and records what reaches past the page's content box on the right, and each table
fragment: whether the table has a header (``thead``), whether this fragment shows it and how
many body rows it holds.
"""

from __future__ import annotations

from pathlib import Path

TOLERANCE = 0.5  # CSS px


def _name(box) -> str:
    el = getattr(box, "element", None)
    if el is None:
        return type(box).__name__
    tag = str(getattr(box, "element_tag", "") or el.tag).split("}")[-1]
    cls, ident = el.get("class"), el.get("id")
    return tag + (f"#{ident}" if ident else "") + (f".{cls.replace(' ', '.')}" if cls else "")


def _text(box, limit: int = 60) -> str:
    out = []
    for b in box.descendants():
        t = getattr(b, "text", None)
        if isinstance(t, str):
            out.append(t)
        if sum(map(len, out)) > limit:
            break
    return " ".join(out)[:limit]


def layout(document) -> list[dict]:
    """One dict per page: ``overflow`` [(box, text, px beyond)], ``tables`` [fragment dicts]."""
    from weasyprint.formatting_structure import boxes

    pages, seen = [], {}
    for page in document.pages:
        pb = page._page_box
        right = pb.content_box_x() + pb.width
        over, tables = [], []
        for top in pb.children:
            if isinstance(top, boxes.MarginBox):
                continue
            for b in top.descendants():
                if getattr(b, "position_x", None) is None or getattr(b, "width", None) is None:
                    continue
                x1 = b.position_x + b.margin_width() - b.margin_right
                if x1 > right + TOLERANCE:
                    over.append((_name(b), _text(b), round(x1 - right, 1)))
                if isinstance(b, boxes.TableBox):
                    key = id(b.element)
                    seen[key] = seen.get(key, 0) + 1
                    groups = [c for c in b.children if isinstance(c, boxes.TableRowGroupBox)]
                    tables.append(
                        {
                            "table": _name(b),
                            "text": _text(b),
                            "fragment": seen[key],
                            "header": any(g.is_header for g in groups),
                            "has_thead": any(
                                str(c.tag).split("}")[-1] == "thead" for c in b.element
                            ),
                            "body_rows": sum(len(g.children) for g in groups if not g.is_header),
                        }
                    )
        pages.append({"overflow": over, "tables": tables})
    return pages


def render(run_dir: Path, write: bool = False) -> list[dict]:
    """Lay out ``run_dir/report.html`` as the report's PDF; write ``report.pdf`` when asked."""
    from workbench.report._html import _pdf_document

    html = (run_dir / "report.html").read_text(encoding="utf-8")
    doc = _pdf_document(html, base=run_dir)
    if write:
        doc.write_pdf(run_dir / "report.pdf")
    return layout(doc)
