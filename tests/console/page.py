"""Loads the console in Debian's chromium-headless-shell through Playwright (no browser of its
own) and checks that it renders its state and its three views; saves a screenshot.

Usage: page.py URL SCREENSHOT.png   (exit status 0 when the page renders, 1 with the reason)
"""
import json
import sys

from playwright.sync_api import sync_playwright

url, shot = sys.argv[1], sys.argv[2]
with sync_playwright() as p:
    browser = p.chromium.launch(executable_path="/usr/bin/chromium-headless-shell",
                                args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"])
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(url)
    # the state: alpha a number, four stages with a rate, a live WebSocket
    page.wait_for_function("() => /^[0-9.]+$/.test(document.getElementById('alpha').textContent)", timeout=20000)
    page.wait_for_function("() => document.querySelectorAll('#stages tbody tr').length === 5", timeout=20000)  # the four stages and the render node
    page.wait_for_function("() => document.getElementById('connection').textContent === 'live'", timeout=20000)
    # the views: three decoded images, updated over the WebSocket (blob: URLs). Their sizes are
    # read in the same evaluation that finds them decoded: each new frame replaces a view's
    # source, and an image whose new source is still decoding has no size for a moment.
    sizes = page.wait_for_function("""() => {
        const imgs = ['operator', 'wrist', 'tripod'].map((v) => document.getElementById('view-' + v));
        const ready = imgs.every((img) => img.complete && img.naturalWidth > 0 && img.src.startsWith('blob:'));
        return ready ? imgs.map((img) => [img.naturalWidth, img.naturalHeight]) : null;
    }""", timeout=30000).json_value()
    rates = page.evaluate("""() => [...document.querySelectorAll('#stages tbody tr')].map((r) => r.children[3].textContent)""")
    page.wait_for_timeout(1500)
    page.screenshot(path=shot, full_page=True)
    print(json.dumps({"sizes": sizes, "rates": rates, "alpha": page.inner_text("#alpha")}))
    browser.close()
