"""``report.html`` in a real browser: headless Chromium loads a comparison report of two
controllers (one with two seeds) and the test asserts that every image has loaded
(``naturalWidth > 0``), that every table has rows of its header's width, and that the console
shows no errors. A deliberately broken copy of the page must fail the same checks.

Chromium is driven through the DevTools protocol over ``--remote-debugging-pipe`` (JSON
messages separated by NUL bytes on file descriptors 3 and 4), so the test needs no Python
package beyond the standard library. The Debian packages ``chromium`` and ``chromium-driver``
are installed by ``make browser`` (a prerequisite of ``make test``); without a Chromium the test
is skipped, saying so.
"""

from __future__ import annotations

import fcntl
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

#: the browser binary (Debian's ``chromium``, or another Chromium-based browser on PATH)
CHROMIUM = next((found for name in ("chromium", "chromium-browser", "google-chrome")
                 if (found := shutil.which(name))), None)
#: how long [s] the browser may take to start, load the page and answer
TIMEOUT_S = 60.0

#: what the page reports about itself once loaded
PROBE = """JSON.stringify({
  images: Array.from(document.images).map(i => ({alt: i.alt, complete: i.complete,
                                                 width: i.naturalWidth})),
  tables: Array.from(document.querySelectorAll('table')).map(t => ({
    rows: t.rows.length, header: t.rows.length ? t.rows[0].cells.length : 0,
    widths: Array.from(t.rows).slice(1).map(r => r.cells.length)})),
  title: document.title})"""


def _above(fd: int, low: int) -> int:
    """``fd`` moved to the lowest free descriptor >= ``low`` (the old one closed)."""
    moved = fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, low)
    os.close(fd)
    return moved


class DevTools:
    """A headless Chromium and one page, spoken to over the DevTools protocol pipe."""

    def __init__(self, binary: str, profile: Path) -> None:
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()
        # above 4, so that placing one end on fd 3 cannot overwrite the other
        to_browser_r, from_browser_w = (_above(fd, 10) for fd in (to_browser_r,
                                                                  from_browser_w))
        flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 "--no-first-run", "--no-default-browser-check", "--disable-extensions",
                 f"--user-data-dir={profile}", "--remote-debugging-pipe", "about:blank"]
        self._stderr = (profile.parent / "chromium.log").open("wb")

        def on_fds_3_and_4() -> None:  # in the child: the browser reads fd 3, writes fd 4
            os.dup2(to_browser_r, 3)
            os.dup2(from_browser_w, 4)

        self.process = subprocess.Popen([binary, *flags], preexec_fn=on_fds_3_and_4,
                                        close_fds=False, stdin=subprocess.DEVNULL,
                                        stdout=subprocess.DEVNULL, stderr=self._stderr)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []
        self.session: str | None = None

    def send(self, method: str, params: dict[str, Any] | None = None) -> dict[str, Any]:
        """Send a command (to the page's session once attached) and return its result."""
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method,
                                   "params": params or {}}
        if self.session is not None:
            message["sessionId"] = self.session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        reply = self._wait(lambda m: m.get("id") == message["id"])
        if "error" in reply:
            raise RuntimeError(f"{method}: {reply['error']}")
        return reply["result"]

    def wait_for(self, method: str) -> dict[str, Any]:
        """The first event ``method`` (recorded or arriving)."""
        for event in self.events:
            if event.get("method") == method:
                return event
        return self._wait(lambda m: m.get("method") == method)

    def _wait(self, wanted: Any) -> dict[str, Any]:
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            while b"\0" in self._buffer:
                raw, self._buffer = self._buffer.split(b"\0", 1)
                message = json.loads(raw)
                if "method" in message:
                    self.events.append(message)
                if wanted(message):
                    return message
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._from_browser], [], [], left)[0]:
                raise TimeoutError(f"no answer from {CHROMIUM} within {TIMEOUT_S} s")
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError(f"{CHROMIUM} closed the pipe (exit {self.process.poll()})")
            self._buffer += chunk

    def open(self, url: str) -> None:
        """A new page, attached, with its console and log recorded, loaded from ``url``."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target,
                                                           "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.send(f"{domain}.enable")
        self.send("Page.navigate", {"url": url})
        self.wait_for("Page.loadEventFired")

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page."""
        result = self.send("Runtime.evaluate", {"expression": expression,
                                                "returnByValue": True})
        return result["result"]["value"]

    def console_errors(self) -> list[str]:
        """Console errors, uncaught exceptions and error log entries of the page so far."""
        out = []
        for event in self.events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.consoleAPICalled" and params.get("type") in ("error",
                                                                               "assert"):
                out.append(" ".join(str(a.get("value", a.get("description", "")))
                                    for a in params.get("args", [])))
            elif method == "Runtime.exceptionThrown":
                details = params["exceptionDetails"]
                out.append(f"{details.get('text', '')} "
                           f"{details.get('exception', {}).get('description', '')}".strip())
            elif method == "Log.entryAdded" and params["entry"].get("level") == "error":
                out.append(params["entry"].get("text", ""))
        return out

    def close(self) -> None:
        try:
            self.session = None
            self.send("Browser.close")
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        os.close(self._to_browser)
        os.close(self._from_browser)
        self._stderr.close()


def load(page: Path, profile: Path) -> tuple[dict[str, Any], list[str]]:
    """Load ``page`` in a fresh headless Chromium: what the page reports (:data:`PROBE`) and
    its console errors."""
    browser = DevTools(CHROMIUM, profile)
    try:
        browser.open(page.resolve().as_uri())
        return json.loads(browser.evaluate(PROBE)), browser.console_errors()
    finally:
        browser.close()


def problems(found: dict[str, Any], errors: list[str]) -> list[str]:
    """Everything wrong with a loaded page: images not loaded, tables without rows or with
    rows of another width than the header, console errors."""
    out = [f"image {i['alt']!r} not loaded" for i in found["images"]
           if not (i["complete"] and i["width"] > 0)]
    for k, table in enumerate(found["tables"]):
        if table["rows"] < 2:
            out.append(f"table {k} has no rows")
        out += [f"table {k}: a row of {w} cells under {table['header']} headers"
                for w in table["widths"] if w != table["header"]]
    return out + [f"console: {e}" for e in errors]


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A report of PPO (two seeds) and a labelled second controller against the optimum on
    three instances (stand-in policies, as in test_compare_metrics)."""
    from test_compare_metrics import _Excitation, _excitation_rollout

    import brachium.rl as rl
    from brachium.compare import compare

    root = tmp_path_factory.mktemp("browser")
    stand_ins = {"ppo-0": _Excitation("ppo", (0.3, 0.05), 0),
                 "ppo-1": _Excitation("ppo", (0.35, 0.05), 1),
                 "weak": _Excitation("ppo", (0.1, 0.1), 7)}
    for name in stand_ins:
        (root / name).mkdir()
    patch = pytest.MonkeyPatch()
    patch.setattr(rl, "load_policy", lambda run_dir: stand_ins[Path(run_dir).name],
                  raising=False)
    patch.setattr(rl, "rollout", _excitation_rollout, raising=False)
    try:
        compare("reach", policies={"PPO": [root / "ppo-0", root / "ppo-1"],
                                   "WEAK": root / "weak"},
                instances=3, seed=2, out=root / "out", scheme="trapezoidal", nodes=25,
                progress=False)
    finally:
        patch.undo()
    return root / "out" / "report.html"


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium on PATH: the browser test needs the "
                    "Debian packages chromium and chromium-driver (make browser installs them)")
def test_the_report_renders_in_a_browser(report: Path, tmp_path: Path) -> None:
    started = time.monotonic()
    found, errors = load(report, tmp_path / "profile")
    assert problems(found, errors) == []
    assert len(found["images"]) == 5  # the distributions and four overlays of instance 0
    assert len(found["tables"]) == 4  # gap, metrics, runs, instances
    gap, metrics, runs, instances = (t["rows"] for t in found["tables"])
    assert (gap, runs, instances) == (1 + 2, 1 + 3, 1 + 3)  # controllers, runs, instances
    assert metrics > 1 + 2 * 10 and (metrics - 1) % 2 == 0  # every metric for both
    assert found["title"] == "PPO, WEAK against OCP: reach"
    assert time.monotonic() - started < TIMEOUT_S


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium on PATH: the browser test needs the "
                    "Debian packages chromium and chromium-driver (make browser installs them)")
def test_a_broken_page_fails_the_browser_checks(report: Path, tmp_path: Path) -> None:
    """The checks can fail: an undecodable image, an empty table and a script error are
    seen."""
    html = report.read_text()
    start = html.index("base64,") + len("base64,")
    broken = html[:start] + "bm90IGEgUE5H" + html[html.index('"', start):]  # "not a PNG"
    broken = broken.replace("</body>", "<table><tr><th>empty</th></tr></table>"
                            "<script>console.error('deliberate'); undefinedCall();</script>"
                            "</body>")
    page = tmp_path / "broken.html"
    page.write_text(broken)
    found, errors = load(page, tmp_path / "profile")
    listed = problems(found, errors)
    assert "image 'distributions' not loaded" in listed
    assert "table 4 has no rows" in listed
    assert any("deliberate" in p for p in listed)
    assert any("ReferenceError: undefinedCall is not defined" in p for p in listed)
