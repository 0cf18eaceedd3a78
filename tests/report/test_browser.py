"""The HTML report of every shipped design in headless Chromium at 1280 px, looked at as laid out.

Chromium and its driver are Debian's (``chromium``, ``chromium-driver``; ``make browser``
installs them); Selenium drives them. Without them these tests fail and say so.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

CHROMIUM = ("chromium", "chromium-browser")
CHROMEDRIVER = "chromedriver"
WIDTH, HEIGHT = 1280, 900

# Every element of the page, laid out: what is wider than its container (its own content
# wider than its box, or its right edge past its parent's content box), figures with no size,
# text with a dotted circle or starting with a combining mark (which is then drawn alone).
LOOK = r"""
const tol = 1, out = {overflow: [], empty: [], dotted: [], combining: [], page: 0};
const name = el => el.tagName.toLowerCase() + (el.id ? '#' + el.id : '') +
  (el.getAttribute('class') ? '.' + el.getAttribute('class').trim().split(/\s+/).join('.') : '');
const snippet = el => (el.textContent || '').replace(/\s+/g, ' ').trim().slice(0, 50);
const contentRight = el => {
  const r = el.getBoundingClientRect(), cs = getComputedStyle(el);
  return r.right - parseFloat(cs.paddingRight) - parseFloat(cs.borderRightWidth);
};
out.page = document.documentElement.scrollWidth - window.innerWidth;
for (const el of document.body.querySelectorAll('*')) {
  if (el.closest('svg') && el.tagName.toLowerCase() !== 'svg') continue;
  const cs = getComputedStyle(el);
  if (cs.display === 'none' || cs.display === 'contents') continue;
  const r = el.getBoundingClientRect();
  if (r.width === 0 && r.height === 0) continue;
  if (el.clientWidth > 0 && el.scrollWidth > el.clientWidth + tol && cs.display !== 'inline')
    out.overflow.push([name(el), snippet(el), el.scrollWidth - el.clientWidth, 'content wider than its box']);
  const p = el.parentElement;
  if (p && p !== document.documentElement && r.right > contentRight(p) + tol)
    out.overflow.push([name(el), snippet(el), Math.round(r.right - contentRight(p)), 'past ' + name(p)]);
}
for (const el of document.querySelectorAll('figure, figure svg, img')) {
  const r = el.getBoundingClientRect();
  if (!(r.width > 0 && r.height > 0)) out.empty.push([name(el), el.closest('figure') ? el.closest('figure').id : '']);
}
const walk = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
for (let n = walk.nextNode(); n; n = walk.nextNode()) {
  const t = n.nodeValue;
  if (t.includes('\u25cc')) out.dotted.push(t.trim().slice(0, 60));
  // a figure's text is drawn glyph by glyph in the PDF (WeasyPrint does not shape SVG text):
  // a combining mark there is drawn alone, on a dotted circle
  const inSvg = n.parentElement && n.parentElement.closest('svg');
  if (inSvg ? /\p{M}/u.test(t) : /^\p{M}/u.test(t))
    out.combining.push([name(n.parentElement), JSON.stringify(t.slice(0, 30))]);
}
return out;
"""


def _executable(names) -> str | None:
    for n in names:
        if shutil.which(n):
            return shutil.which(n)
    return None


@pytest.fixture(scope="session")
def browser():
    chromium, driver_path = _executable(CHROMIUM), _executable((CHROMEDRIVER,))
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.fail("Selenium is not installed: pip install -e '.[test]' (or `make browser`).")
    if chromium is None or driver_path is None:
        pytest.fail(
            "Headless Chromium is needed to look at the HTML reports and "
            f"{'chromium' if chromium is None else 'chromedriver'} is not on PATH: run "
            "`make browser` (apt-get install chromium chromium-driver)."
        )
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for arg in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        f"--window-size={WIDTH},{HEIGHT}",
    ):
        opts.add_argument(arg)
    drv = webdriver.Chrome(service=Service(driver_path), options=opts)
    yield drv
    drv.quit()


@pytest.fixture(scope="session")
def looked_at(browser, shipped_report):
    browser.get((Path(shipped_report) / "report.html").resolve().as_uri())
    return browser.execute_script(LOOK)


def test_the_window_is_1280_px_wide(browser):
    assert browser.execute_script("return window.innerWidth") == WIDTH


def test_no_element_overflows_its_container(looked_at):
    assert looked_at["page"] <= 0, f"the page is {looked_at['page']} px wider than the window"
    bad = looked_at["overflow"]
    assert not bad, f"{len(bad)} elements overflow horizontally:\n" + "\n".join(
        f"{n} ({t!r}): {px} px, {why}" for n, t, px, why in bad[:20]
    )


def test_every_figure_has_a_size(looked_at):
    assert not looked_at["empty"], f"figures with no rendered size: {looked_at['empty']}"


def test_no_text_has_a_dotted_circle_or_a_lone_combining_mark(looked_at):
    assert not looked_at["dotted"], f"text with U+25CC: {looked_at['dotted'][:10]}"
    assert not looked_at["combining"], (
        "text with a combining mark drawn alone (on a dotted circle in the PDF): "
        f"{looked_at['combining'][:10]}"
    )
