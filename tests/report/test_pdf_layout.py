"""The PDF report of every shipped design, looked at as pages: margins, clipping, headers, text.

The pages are rendered to images with poppler's ``pdftoppm`` and nothing may be drawn in the
page margins (the page number in the bottom margin excepted); WeasyPrint's laid-out boxes say
what reaches past the content box (a table too wide for the page is clipped there) and
whether a table continued on a new page repeats its header; the text pypdf extracts must hold
every metric column header of the HTML comparison table.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import unicodedata

import numpy as np
import pytest
from htmltree import parse

DPI = 60
INK = 245  # a grey level below this is drawn content (white paper is 255)
CM = DPI / 2.54


def _need(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        pytest.fail(
            f"{tool} is not installed: the PDF pages cannot be looked at. Install poppler-utils "
            "(`make browser`, or apt-get install poppler-utils)."
        )
    return path


def _margins(html: str) -> tuple[float, float]:
    m = re.search(r"@page\s*\{[^}]*?margin:\s*([\d.]+)cm\s+([\d.]+)cm", html)
    assert m, "the report's @page rule gives no margin in cm"
    return float(m.group(1)), float(m.group(2))


def _read_pgm(path) -> np.ndarray:
    data = path.read_bytes()
    head = re.match(rb"P5\s+(\d+)\s+(\d+)\s+(\d+)\s", data)
    w, h = int(head.group(1)), int(head.group(2))
    return np.frombuffer(data[head.end() :], np.uint8)[: w * h].reshape(h, w)


def test_nothing_is_drawn_in_the_page_margins(shipped_report, tmp_path):
    pdftoppm = _need("pdftoppm")
    vert, horiz = _margins((shipped_report / "report.html").read_text(encoding="utf-8"))
    subprocess.run(
        [
            pdftoppm,
            "-r",
            str(DPI),
            "-gray",
            str(shipped_report / "report.pdf"),
            str(tmp_path / "p"),
        ],
        check=True,
    )
    pages = sorted(tmp_path.glob("p-*.pgm"))
    assert pages
    bad = []
    for path in pages:
        img = _read_pgm(path)
        h, w = img.shape
        mx, my = int(horiz * CM) - 2, int(vert * CM) - 2  # 2 px for anti-aliasing
        strips = {
            "left": img[:, :mx],
            "right": img[:, w - mx :],
            "top": img[:my, :],
            # the page number sits in the middle of the bottom margin
            "bottom": np.hstack([img[h - my :, : int(0.35 * w)], img[h - my :, int(0.65 * w) :]]),
        }
        for side, strip in strips.items():
            cols = np.nonzero((strip < INK).any(axis=0))[0]
            if cols.size:
                bad.append(f"{path.stem}: {side} margin, {int((strip < INK).sum())} dark pixels")
    assert not bad, "content drawn in the page margins:\n" + "\n".join(bad)


def test_no_box_reaches_past_the_page_content_box(pdf_layout):
    bad = [
        f"page {i + 1}: {name} ({text!r}) {px} px past the right edge"
        for i, page in enumerate(pdf_layout)
        for name, text, px in page["overflow"]
    ]
    assert not bad, "clipped at the right edge of the page:\n" + "\n".join(bad[:20])


def test_tables_repeat_their_header_and_never_leave_it_alone(pdf_layout):
    bad = []
    for i, page in enumerate(pdf_layout):
        for t in page["tables"]:
            if t["has_thead"] and t["fragment"] > 1 and not t["header"]:
                bad.append(f"page {i + 1}: {t['table']} continues without its header")
            if t["header"] and t["body_rows"] == 0:
                bad.append(f"page {i + 1}: {t['table']} header alone ({t['text']!r})")
    assert not bad, "\n".join(bad)


@pytest.fixture(scope="session")
def pdf_text(shipped_report) -> str:
    from pypdf import PdfReader

    return "\n".join(p.extract_text() for p in PdfReader(shipped_report / "report.pdf").pages)


def _flat(text: str) -> str:
    return re.sub(r"[\s\u00ad\u200b]+", "", unicodedata.normalize("NFC", text))


def test_every_metric_column_header_is_in_the_pdf_text(shipped_report, pdf_text):
    doc = parse((shipped_report / "report.html").read_text(encoding="utf-8"))
    headers = [
        th.text()
        for table in doc.find_all("table", cls="comparison")
        for th in table.find_all("th")
    ]
    assert headers, "the report has no comparison table header"
    text = _flat(pdf_text)
    missing = [h for h in headers if _flat(h) not in text]
    assert not missing, f"comparison headers missing from the PDF text: {missing}"


def test_the_pdf_text_has_no_dotted_circle(pdf_text):
    text = pdf_text
    at = [m.start() for m in re.finditer("\u25cc", text)]
    assert not at, (
        f"{len(at)} dotted circles (U+25CC, a combining mark drawn alone) in the PDF text, e.g. "
        + repr(text[max(at[0] - 30, 0) : at[0] + 10])
        if at
        else ""
    )
