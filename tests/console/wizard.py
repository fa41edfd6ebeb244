"""Calibrates a running pipeline through the console's wizard in a real browser, as a person
would: Start, then Accept each stroke's fit when the wizard shows it (Redo a refused one),
until the calibration is saved and in use. Prints the state's wizard object at the end.

Usage: wizard.py URL [SCREENSHOT.png]   (URL: the console's, with its token; the screenshot is
taken while the x stroke records)
"""
import json
import sys
import time
import urllib.parse
import urllib.request

from playwright.sync_api import sync_playwright

url = sys.argv[1]
shot = sys.argv[2] if len(sys.argv) > 2 else None


parts = urllib.parse.urlsplit(url)
base = f"{parts.scheme}://{parts.netloc}"
token = urllib.parse.parse_qs(parts.query)["token"][0]


def state():
    request = urllib.request.Request(base + "/api/state", headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(request, timeout=5) as r:
        return json.load(r)


with sync_playwright() as p:
    browser = p.chromium.launch(executable_path="/usr/bin/chromium-headless-shell",
                                args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"])
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(url)
    page.wait_for_function("() => document.getElementById('connection').textContent === 'live'", timeout=20000)
    page.click("#wizard-start")
    accepted, redone, deadline = set(), 0, time.time() + 120
    while time.time() < deadline:
        w = state().get("wizard") or {}
        phase = w.get("phase")
        if phase == "done" and len(accepted) == 3:
            break
        if shot and phase == "recording" and w.get("axis") == "y":
            page.wait_for_timeout(800)
            page.screenshot(path=shot, full_page=True)
            shot = None
        if phase == "review" and w["axis"] not in accepted:
            page.wait_for_function("() => !document.getElementById('wizard-accept').disabled", timeout=5000)
            page.click("#wizard-accept")
            accepted.add(w["axis"])
        elif phase == "refused":
            redone += 1
            if redone > 3:
                sys.exit(f"the wizard refused the strokes: {w.get('message')}")
            page.click("#wizard-redo")
            time.sleep(0.5)
        time.sleep(0.2)
    else:
        sys.exit(f"the wizard did not finish: {state().get('wizard')}")
    page.wait_for_function("() => document.getElementById('calibration-quality').textContent.startsWith('in use')", timeout=10000)
    print(json.dumps(state()["wizard"]))
    browser.close()
