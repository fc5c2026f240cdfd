"""HTTP plumbing of the annotation app (standard library `http.server`).

Routes (JSON unless said; errors are {"error": "one line"} with the status below):

    GET  /                               the page (static/index.html)
    GET  /static/PATH                    the page's files (static/), vendored three.js
    GET  /api/info                       root, keypoint names and colours, model, options
    GET  /api/scans?sort=name|doubt|plausibility|state
                                         {scans: [row], pending}  (folder.ScanFolder.row)
    GET  /api/scans/NAME                 row + annotation {keypoints, version, error}
    GET  /api/scans/NAME/cloud           binary points + camera ids (folder.encode_cloud)
    GET  /api/scans/NAME/prediction      {keypoints, confidence, low_confidence, has_heat,
                                          method, plausibility, placed}
    GET  /api/scans/NAME/heat            binary uint8 heat (folder.encode_heat)
    PUT  /api/scans/NAME/annotation      {keypoints, base_version, force} -> {version}

400 bad input, 403 a Host header that is not this server's (DNS rebinding), 404 no such
scan / file / route, 409 the CSV changed on disk since it was opened. Path segments are
split before they are percent-decoded and a scan name is a plain file stem
(folder.SCAN_NAME), so no request reaches a file outside ROOT or static/.
"""
from __future__ import annotations

import json
import sys
import threading
import traceback
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, unquote, urlsplit

from semkp.annotate.folder import Conflict, NotFound, ScanFolder
from semkp.errors import SemkpError

STATIC = Path(__file__).resolve().parent / "static"
#: Largest request body accepted (a save is a few hundred bytes).
MAX_BODY = 1 << 20
CONTENT_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                 ".css": "text/css; charset=utf-8", ".png": "image/png",
                 ".svg": "image/svg+xml", ".md": "text/plain; charset=utf-8", "": "text/plain"}
LOOPBACK = ("127.0.0.1", "localhost", "::1", "[::1]")


class AnnotateServer(ThreadingHTTPServer):
    """A ThreadingHTTPServer that knows its ScanFolder (one thread per request)."""
    daemon_threads = True

    def __init__(self, folder: ScanFolder, host: str = "127.0.0.1", port: int = 8765,
                 quiet: bool = True):
        self.folder = folder
        self.quiet = quiet
        super().__init__((host, port), Handler)

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
        return f"http://{'[' + shown + ']' if ':' in shown else shown}:{port}/"

    def allowed_host(self, header: str | None) -> bool:
        """Bound to loopback, only requests that name a loopback host are served, so a
        web page elsewhere cannot reach the app through a rebound DNS name."""
        bound = self.server_address[0]
        if bound not in LOOPBACK:
            return True  # host= opened it to the network on purpose
        if not header:
            return False
        name = header.rsplit(":", 1)[0] if not header.endswith("]") else header
        return name in LOOPBACK


def serve_in_thread(server: AnnotateServer) -> threading.Thread:
    """Start serving in a daemon thread (tests; `server.shutdown()` stops it)."""
    t = threading.Thread(target=server.serve_forever, name="annotate-http", daemon=True)
    t.start()
    return t


class Handler(BaseHTTPRequestHandler):
    server: AnnotateServer
    protocol_version = "HTTP/1.1"

    # ------------------------------------------------------------------ dispatch
    def do_GET(self):
        self._handle("GET")

    def do_PUT(self):
        self._handle("PUT")

    def _handle(self, method: str) -> None:
        try:
            if not self.server.allowed_host(self.headers.get("Host")):
                return self._json({"error": "request refused: Host header is not this "
                                            "server's"}, HTTPStatus.FORBIDDEN)
            url = urlsplit(self.path)
            # split first, decode after: "%2F" inside a segment stays inside it
            parts = [unquote(p) for p in url.path.split("/")[1:]]
            if method == "GET" and parts in ([""], ["index.html"]):
                return self._file(STATIC / "index.html")
            if method == "GET" and parts[0] == "static":
                return self._static(parts[1:])
            if parts[0] == "api":
                return self._api(method, parts[1:], parse_qs(url.query))
            raise NotFound(f"no such page: {url.path}")
        except Conflict as e:
            self._json({"error": str(e)}, HTTPStatus.CONFLICT)
        except NotFound as e:
            self._json({"error": str(e)}, HTTPStatus.NOT_FOUND)
        except SemkpError as e:
            self._json({"error": str(e)}, HTTPStatus.BAD_REQUEST)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the page went away mid-answer (it switched scans)
        except Exception as e:  # a bug in semkp: say so on the page, keep serving
            traceback.print_exc()
            self._json({"error": f"internal error in semkp.annotate ({type(e).__name__}: "
                                 f"{e}); please report it"}, HTTPStatus.INTERNAL_SERVER_ERROR)

    def _api(self, method: str, parts: list[str], query: dict) -> None:
        folder = self.server.folder
        if method == "GET" and parts == ["info"]:
            return self._json(folder.info())
        if method == "GET" and parts == ["scans"]:
            return self._json(folder.listing(query.get("sort", ["name"])[0]))
        if len(parts) >= 2 and parts[0] == "scans":
            name, rest = parts[1], parts[2:]
            if method == "GET" and rest == []:
                return self._json(folder.scan(name))
            if method == "GET" and rest == ["cloud"]:
                return self._bytes(folder.cloud_bytes(name))
            if method == "GET" and rest == ["prediction"]:
                return self._json(folder.prediction(name))
            if method == "GET" and rest == ["heat"]:
                return self._bytes(folder.heat_bytes(name))
            if method == "PUT" and rest == ["annotation"]:
                return self._json(folder.save(name, self._body_json()))
        raise NotFound(f"no such API route: {method} /api/{'/'.join(parts)}")

    # ------------------------------------------------------------------ static files
    def _static(self, parts: list[str]) -> None:
        if not parts or any(p in ("", ".", "..") or p.startswith(".") or "/" in p
                            or "\\" in p or "\x00" in p for p in parts):
            raise NotFound("no such file under /static/")
        path = STATIC.joinpath(*parts).resolve()
        if not path.is_relative_to(STATIC) or not path.is_file():
            raise NotFound("no such file under /static/")
        self._file(path)

    def _file(self, path: Path) -> None:
        data = path.read_bytes()
        ctype = CONTENT_TYPES.get(path.suffix, "application/octet-stream")
        self._send(data, ctype, HTTPStatus.OK, cache="no-cache")

    # ------------------------------------------------------------------ bodies
    def _body_json(self):
        try:
            n = int(self.headers.get("Content-Length") or 0)
        except ValueError:
            raise SemkpError("bad Content-Length") from None
        if n > MAX_BODY:
            raise SemkpError(f"request body of {n} bytes is larger than {MAX_BODY}")
        raw = self.rfile.read(n)
        try:
            return json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise SemkpError(f"request body is not JSON ({e})") from None

    def _json(self, obj, status: HTTPStatus = HTTPStatus.OK) -> None:
        # allow_nan=False: the page's JSON.parse would fail on NaN
        data = json.dumps(obj, allow_nan=False).encode("utf-8")
        self._send(data, "application/json", status)

    def _bytes(self, data: bytes) -> None:
        self._send(data, "application/octet-stream", HTTPStatus.OK)

    def _send(self, data: bytes, ctype: str, status: HTTPStatus, cache: str = "no-store"):
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", cache)
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, format, *args):  # noqa: A002 (http.server's name)
        if not self.server.quiet:
            sys.stderr.write(f"annotate: {self.address_string()} {format % args}\n")
