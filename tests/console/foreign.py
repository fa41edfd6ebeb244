"""What a page of another origin can do to the console, in a real browser (Debian's
chromium-headless-shell through Playwright): it is served from another port on 127.0.0.1 (the
same *site* as the console, so the operator's SameSite=Strict cookie goes with its requests) and
tries everything a web page can: read the state (fetch, with and without CORS), open the
WebSocket, load a view as an image, and press the buttons (a simple POST, a form POST, a JSON
POST). Run twice in one browser profile: before the operator opened the console (no cookie) and
after (the operator's session cookie in the profile). Then the operator's own page must still
work: live over its WebSocket.

Usage: foreign.py CONSOLE_URL EVIL_PORT   (prints a JSON report)
"""
import http.server
import json
import sys
import threading
import urllib.parse

from playwright.sync_api import sync_playwright

console_url, evil_port = sys.argv[1], int(sys.argv[2])
parts = urllib.parse.urlsplit(console_url)
console = f"{parts.scheme}://{parts.netloc}"
ws_scheme = "wss" if parts.scheme == "https" else "ws"

ATTACK = f"""<!doctype html><meta charset=utf-8><title>not the console</title>
<form id=f method=POST action="{console}/api/swap/mono" target=sink><input name=a value=b></form>
<iframe name=sink></iframe>
<script>
const r = {{ws_open: false, ws_messages: 0, ws_bytes: 0, reads: {{}}, posts: {{}}, img: null}};
window.report = r;
const ws = new WebSocket("{ws_scheme}://{parts.netloc}/ws");
ws.onopen = () => {{ r.ws_open = true; }};
ws.onmessage = (e) => {{ r.ws_messages++; r.ws_bytes += (e.data.byteLength || e.data.length || 0); }};
async function read(name, init) {{
  try {{ const x = await fetch("{console}/api/state", init); r.reads[name] = {{status: x.status, type: x.type, body: (await x.text()).length}}; }}
  catch (e) {{ r.reads[name] = {{error: String(e)}}; }}
}}
async function post(name, path, init) {{
  try {{ const x = await fetch("{console}" + path, Object.assign({{method: "POST", credentials: "include"}}, init)); r.posts[name] = {{status: x.status, type: x.type}}; }}
  catch (e) {{ r.posts[name] = {{error: String(e)}}; }}
}}
const img = new Image();
img.onload = () => {{ r.img = "loaded " + img.naturalWidth + "x" + img.naturalHeight; }};
img.onerror = () => {{ r.img = "error"; }};
img.src = "{console}/api/view/operator.jpg";
(async () => {{
  await read("cors", {{credentials: "include"}});
  await read("no-cors", {{credentials: "include", mode: "no-cors"}});
  await post("simple", "/api/restart/arm", {{mode: "no-cors", headers: {{"Content-Type": "text/plain"}}, body: "{{}}"}});
  await post("json", "/api/wizard/start", {{headers: {{"Content-Type": "application/json"}}, body: "{{}}"}});
  await post("json-no-cors", "/api/swap/mono", {{mode: "no-cors", headers: {{"Content-Type": "application/json"}}, body: "{{}}"}});
  document.getElementById("f").submit();
  setTimeout(() => {{ r.done = true; }}, 3000);
}})();
</script>"""


class Attack(http.server.BaseHTTPRequestHandler):
    def do_GET(self):
        body = ATTACK.encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args):
        pass


server = http.server.ThreadingHTTPServer(("127.0.0.1", evil_port), Attack)
threading.Thread(target=server.serve_forever, daemon=True).start()
evil = f"http://127.0.0.1:{evil_port}/"


def attack(context):
    page = context.new_page()
    page.goto(evil)
    page.wait_for_function("() => window.report && window.report.done", timeout=20000)
    report = page.evaluate("() => window.report")
    page.close()
    return report


report = {}
with sync_playwright() as p:
    browser = p.chromium.launch(executable_path="/usr/bin/chromium-headless-shell",
                                args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"])
    context = browser.new_context(ignore_https_errors=True)
    report["without_cookie"] = attack(context)
    # the operator opens the console in the same profile: the session cookie is set
    page = context.new_page()
    page.goto(console_url)
    page.wait_for_function("() => document.getElementById('connection').textContent === 'live'", timeout=20000)
    report["operator_address_bar"] = page.url
    report["cookies"] = [{k: c[k] for k in ("name", "httpOnly", "sameSite")} for c in context.cookies()]
    report["with_cookie"] = attack(context)
    # and the operator's page still works, after all that
    page.reload()
    page.wait_for_function("() => document.getElementById('connection').textContent === 'live'", timeout=20000)
    page.wait_for_function("() => /^[0-9.]+$/.test(document.getElementById('alpha').textContent)", timeout=20000)
    report["operator_page_live"] = True
    browser.close()
server.shutdown()
print(json.dumps(report))
