"""``kinid view``'s live viewer: the run's page served on localhost by the standard library.

:class:`ViewServer` listens first and builds the page in a thread, so the URL is printed at
once (the model and data take a second or two to read); a request that comes before the page is
ready waits for it. Only ``127.0.0.1`` is served, and only ``/`` (the page).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

__all__ = ["ViewServer"]


class ViewServer:
    """Serve the page that ``build`` returns on ``http://127.0.0.1:PORT/``.

    Args:
        build: Makes the page's HTML (called once, in a thread).
        port: The port (0: any free one).
    """

    def __init__(self, build: Callable[[], str], port: int = 0) -> None:
        self._ready = threading.Event()
        self._page: bytes = b""
        self._error: str | None = None
        server = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 - the http.server name
                if self.path == "/favicon.ico":  # the browser asks; the page has none
                    self._send(204, "image/x-icon", b"")
                    return
                if self.path.split("?")[0] not in ("/", "/index.html"):
                    self.send_error(404, "kinid view serves only /")
                    return
                server._ready.wait()
                if server._error is not None:
                    body = ("kinid view: " + server._error).encode("utf-8")
                    self._send(500, "text/plain; charset=utf-8", body)
                    return
                self._send(200, "text/html; charset=utf-8", server._page)

            def _send(self, status: int, kind: str, body: bytes) -> None:
                self.send_response(status)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args) -> None:  # quiet: the terminal shows the URL only
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self.httpd.daemon_threads = True
        self._builder = threading.Thread(target=self._build, args=(build,), daemon=True)
        self._builder.start()

    def _build(self, build: Callable[[], str]) -> None:
        try:
            self._page = build().encode("utf-8")
        except Exception as exc:  # noqa: BLE001 - shown to the browser and the terminal
            self._error = str(exc) or type(exc).__name__
        finally:
            self._ready.set()

    @property
    def url(self) -> str:
        """The page's address."""
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/"

    def wait_ready(self, timeout: float | None = None) -> str | None:
        """Wait for the page; return the error that stopped it being built (None: it is ready)."""
        self._ready.wait(timeout)
        return self._error

    def serve_forever(self) -> None:
        """Serve until :meth:`shutdown` (or Ctrl-C in the caller)."""
        self.httpd.serve_forever(poll_interval=0.2)

    def shutdown(self) -> None:
        """Stop serving and close the socket."""
        self.httpd.shutdown()
        self.httpd.server_close()

    def __enter__(self) -> ViewServer:
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.server_close()
