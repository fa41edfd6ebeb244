"""Checks a console served over HTTPS: the certificate it serves has the fingerprint it printed,
a client that trusts that certificate (and checks the address it connected to against it) reads
the state with the token, and plain HTTP on the same port gets no answer.

Usage: https.py CONSOLE_URL   (prints a JSON report)
"""
import hashlib
import json
import socket
import ssl
import sys
import urllib.parse
import urllib.request

url = sys.argv[1]
parts = urllib.parse.urlsplit(url)
host, port = parts.hostname, parts.port
token = urllib.parse.parse_qs(parts.query)["token"][0]
pem = ssl.get_server_certificate((host, port))
der = ssl.PEM_cert_to_DER_cert(pem)
fingerprint = ":".join(f"{b:02X}" for b in hashlib.sha256(der).digest())
context = ssl.create_default_context(cadata=pem)  # hostname checked against the certificate
request = urllib.request.Request(f"https://{host}:{port}/api/state", headers={"Authorization": f"Bearer {token}"})
with urllib.request.urlopen(request, context=context, timeout=10) as r:
    status, state = r.status, json.load(r)
plain = None
with socket.create_connection((host, port), timeout=5) as s:
    s.sendall(f"GET /api/state HTTP/1.1\r\nHost: {host}:{port}\r\nAuthorization: Bearer {token}\r\n\r\n".encode())
    try:
        plain = s.recv(100).decode(errors="replace")
    except (socket.timeout, ConnectionResetError):
        plain = ""
print(json.dumps({"fingerprint": fingerprint, "status": status, "has_stages": "stages" in state,
                  "plain_http_answer": plain.startswith("HTTP/1.1 200")}))
