"""Share links are untrusted input: HTML in a link's keys or values must never become markup.

Each test opens the real served dashboard in headless Chromium with a crafted link that puts a
script / img / svg / attribute-breaking payload into the key AND the value of every field the
dashboard reads (each scenario parameter, ``view``, ``seed``, ``preset``) and asserts that
- no JavaScript dialog opens (every payload calls ``alert``),
- no element the payloads would create exists anywhere in the DOM (shadow roots included:
  Playwright's CSS locators pierce them), and no ``window.__pwned`` was set,
- the payload is shown as text in the notice (so the test cannot pass by showing nothing).
"""

from __future__ import annotations

import urllib.parse

import pytest
from playwright.sync_api import expect

from linkacq.scenario import parameter_names
from test_browser import _serve

pytestmark = pytest.mark.browser

#: Payloads that fire alert(...) if inserted as markup, in element content or in an attribute.
PAYLOADS = [
    "<img src=x onerror=\"window.__pwned=1;alert(1)\">",
    "<script>window.__pwned=1;alert(2)</script>",
    "<svg onload=\"window.__pwned=1;alert(3)\"></svg>",
    "\"><img src=x onerror=\"window.__pwned=1;alert(4)\">",
    "'><svg/onload='window.__pwned=1;alert(5)'>",
    "[link](javascript:alert(6)) <iframe srcdoc=\"<script>parent.alert(7)</script>\"></iframe>",
]
#: Elements and attributes that only a payload would put on the page.
INJECTED = ("img[src='x'], svg[onload], iframe[srcdoc], [onerror], [onload], "
            "a[href^='javascript:']")
FIELDS = [*parameter_names(), "view", "seed", "preset"]


@pytest.fixture(scope="module")
def server():
    yield from _serve("app.fakemc:run")


def _watch(page):
    dialogs = []

    def on_dialog(d):
        dialogs.append(d.message)
        d.dismiss()

    page.on("dialog", on_dialog)
    return dialogs


def _assert_clean(page, dialogs):
    assert dialogs == []
    assert page.locator(INJECTED).count() == 0
    assert page.evaluate("() => window.__pwned === undefined")
    scripts = page.evaluate("() => [...document.scripts].map(s => s.text)"
                            ".filter(t => t.includes('__pwned'))")
    assert scripts == []


@pytest.mark.parametrize("payload", PAYLOADS, ids=range(len(PAYLOADS)))
def test_payload_in_every_key_and_value_stays_text(server, page, payload):
    dialogs = _watch(page)
    query = {name: payload for name in FIELDS}
    query[payload] = "1"  # an unknown key
    page.goto(server + "/main?" + urllib.parse.urlencode(query))
    notice = page.locator(".query-notice")
    expect(notice).to_contain_text("detection_radius", timeout=30_000)
    # the key-number card rendered too (the page is up, not merely failed to start)
    expect(page.locator(".key-numbers")).to_contain_text("T_rev", timeout=30_000)
    # shown as text: the payload's characters reach the notice verbatim (values quoted in a
    # message are cut to 40 characters)
    expect(notice).to_contain_text(payload[:30])
    _assert_clean(page, dialogs)


def test_payload_in_uploaded_file_name_stays_text(server, page):
    """An uploaded PSD's file name is quoted in the error of a malformed table."""
    dialogs = _watch(page)
    page.goto(server + "/main?psd_shape=table&psd_table=[[0.01,1],[1,1]]")
    expect(page.locator(".key-numbers")).to_contain_text("T_rev", timeout=30_000)
    name = "<img src=x onerror=\"window.__pwned=1;alert(8)\">.csv"
    page.locator(".ctl-upload input[type=file]").set_input_files(
        files=[{"name": name, "mimeType": "text/csv", "buffer": b"f,psd\nnot,a number\n"}])
    err = page.locator(".input-error")
    expect(err).to_contain_text("Uploaded PSD not used", timeout=30_000)
    expect(err).to_contain_text("<img src=x")
    _assert_clean(page, dialogs)
