"""animation.html and report.html in a real browser: headless Chromium (Debian's
``chromium``) driven by Playwright with ``executable_path``. No console errors, no network
request (everything but ``file:`` and ``data:`` is aborted and recorded), a WebGL canvas
with drawn pixels, the slider moves the drawn legs, and the report's table shows the
certified methods; where there are forces (payload.yaml), the switch of the legs' colouring
between |f| / f_max and the stroke margin. Skipped, with the reason, only when no browser can
be had; ``.ci/run`` installs chromium so CI runs it."""

from __future__ import annotations

import io
import os
import shutil

import numpy as np
import pytest

#: where Debian's package puts it; CHROMIUM overrides
CANDIDATES = ("chromium", "chromium-browser", "/usr/bin/chromium")
#: a slow shared machine: software WebGL parses and draws plotly.js in 5-15 s
LOAD_TIMEOUT_MS = 120_000


def _chromium() -> str | None:
    for name in (os.environ.get("CHROMIUM"), *CANDIDATES):
        if name and (path := shutil.which(name)):
            return path
    return None


@pytest.fixture(scope="module")
def browser():
    exe = _chromium()
    try:
        from playwright.sync_api import Error, sync_playwright
    except ImportError:
        pytest.skip("no browser driver: playwright is not installed (pip install -e '.[dev]')")
    with sync_playwright() as pw:
        try:  # Debian's chromium; without it, a browser of `playwright install` if any
            b = pw.chromium.launch(
                executable_path=exe,
                # root in CI needs --no-sandbox; software WebGL where there is no GPU
                args=["--no-sandbox", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"],
            )
        except Error as exc:
            if exe is not None:
                raise
            pytest.skip(
                "no browser: Debian's chromium is not installed (apt-get install chromium) "
                f"and playwright has none ({str(exc).splitlines()[0][:120]})"
            )
        try:
            yield b
        finally:
            b.close()


class Watched:
    """A page whose console errors, page errors and non-file requests are recorded."""

    def __init__(self, browser):
        self.context = browser.new_context(viewport={"width": 1280, "height": 900})
        self.page = self.context.new_page()
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(f"pageerror: {e}"))
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.route("**/*", self._route)

    def _route(self, route):
        url = route.request.url
        if url.startswith(("file:", "data:")):
            route.continue_()
        else:
            route.abort()

    def network(self) -> list[str]:
        return [u for u in self.requests if not u.startswith(("file:", "data:"))]

    def close(self):
        self.context.close()


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


@pytest.mark.slow
def test_animation_renders_and_the_slider_moves_the_legs(browser, paper_run):
    _, out, results = paper_run
    w = Watched(browser)
    page = w.page
    try:
        page.goto((out / "animation.html").as_uri())
        page.wait_for_function(
            "window.hybridView && window.hybridView.state.ready", timeout=LOAD_TIMEOUT_MS
        )
        assert page.evaluate("window.hybridView.state.method") == "optimal"
        # a WebGL canvas: the one plotly's 3-D scene draws into
        gl = page.evaluate(
            """() => Array.from(document.querySelectorAll('#robot canvas')).map((c, i) => {
                 const ctx = c.getContext('webgl2') || c.getContext('webgl');
                 if (ctx) c.setAttribute('data-webgl', String(i));
                 return !!ctx; })"""
        )
        assert any(gl), "no WebGL canvas"
        canvas = page.locator("#robot canvas[data-webgl]").first
        hex_x = "() => Array.from(document.getElementById('robot').data[7].x)"
        before_x = page.evaluate(hex_x)
        before = _pixels(canvas.screenshot())
        background = np.all(before >= 240, axis=2)  # white and the light axis walls
        assert (~background).mean() > 0.01, "the 3-D view is blank"
        colours = {tuple(p) for p in before.reshape(-1, 3)[::97]}
        assert len(colours) > 20
        # move the slider as a user does: focus it, press End (the last instant)
        page.focus("#time")
        page.keyboard.press("End")
        page.wait_for_function("window.hybridView.state.t > 2.9", timeout=10_000)
        page.wait_for_timeout(500)
        after_x = page.evaluate(hex_x)
        assert after_x != before_x and len(after_x) == 18
        after = _pixels(canvas.screenshot())
        changed = np.any(np.abs(after - before) > 30, axis=2).mean()
        assert changed > 0.002, f"the drawn legs did not move ({changed:.4%} pixels changed)"
        t_end = page.evaluate("window.hybridView.state.t")
        assert t_end == pytest.approx(results["optimal"]["duration_s"], abs=0.011)
        assert "s / " in page.text_content("#tlabel")
        # the method switch, then play for a moment
        page.select_option("#method", "greedy")
        assert page.evaluate("window.hybridView.state.method") == "greedy"
        assert float(page.get_attribute("#time", "max")) == pytest.approx(
            results["greedy"]["duration_s"], abs=0.011
        )
        page.focus("#time")
        page.keyboard.press("Home")
        page.click("#play")
        page.wait_for_function("window.hybridView.state.t > 0.2", timeout=20_000)
        page.click("#play")  # pause (the click's handler may run after a slow frame)
        page.wait_for_function("!window.hybridView.state.playing", timeout=10_000)
        t_paused = page.evaluate("window.hybridView.state.t")
        page.wait_for_timeout(300)
        assert page.evaluate("window.hybridView.state.t") == t_paused  # it stays paused
        assert page.text_content("#play") == "Play"
        assert "greedy: t = " in page.text_content("#status")
        # no force limits: no colouring switch, the page of before
        assert page.locator("#colouring").count() == 0
        assert page.evaluate("window.hybridView.setColouring === undefined")
        assert "max |f|" not in page.text_content("#status")
        assert w.errors == [], w.errors
        assert w.network() == [], w.network()
    finally:
        w.close()


@pytest.mark.slow
def test_report_shows_the_certified_methods(browser, paper_run):
    _, out, results = paper_run
    w = Watched(browser)
    page = w.page
    try:
        page.goto((out / "report.html").as_uri())
        heads = page.locator("#comparison thead th").all_text_contents()
        assert heads[1:] == list(results)
        cells = page.locator('#comparison tr[data-row="certified"] td').all_text_contents()
        assert cells == ["yes" if results[m]["certified"] else "NO" for m in results]
        assert cells == ["NO", "yes", "yes", "yes"]
        assert "Certified: greedy, optimal, optimal_fast" in page.text_content("#verdict")
        widths = page.evaluate("Array.from(document.images).map(i => i.naturalWidth)")
        assert len(widths) == 4 and min(widths) > 100  # the embedded figures decode
        assert page.get_attribute("#animation-link", "href") == "animation.html"
        assert w.errors == [], w.errors
        assert w.network() == [], w.network()
    finally:
        w.close()


@pytest.fixture(scope="module")
def payload_animation(tmp_path_factory):
    """animation.html of payload.yaml (forces, caps 139.5 N) and its run."""
    from _payload_run import payload_outcome

    from hybrid_opt.outputs._animation import write_animation

    outcome = payload_outcome()
    path, _ = write_animation(tmp_path_factory.mktemp("payload-view"), outcome)
    return path, outcome


#: the drawn colours of the hexapod legs (trace 7), its colour range and colour bar title
HEX_LINE = """() => { const l = document.getElementById('robot').data[7].line;
  return {color: Array.from(l.color), cmin: l.cmin, cmax: l.cmax,
          title: l.colorbar.title.text, ticks: Array.from(l.colorbar.ticktext)}; }"""


@pytest.mark.slow
def test_animation_switches_the_legs_between_force_and_stroke(browser, payload_animation):
    path, outcome = payload_animation
    f_max = np.asarray(outcome.problem.robot.f_max, dtype=float)
    w = Watched(browser)
    page = w.page
    try:
        page.goto(path.as_uri())
        page.wait_for_function(
            "window.hybridView && window.hybridView.state.ready", timeout=LOAD_TIMEOUT_MS
        )
        view = "window.hybridView"
        assert page.evaluate(f"{view}.state.colouring") == "force"  # forces: the default
        assert page.input_value("#colouring") == "force"
        page.evaluate(f"{view}.setTime(0.7)")
        k = page.evaluate(f"{view}.state.frame")
        m = page.evaluate(f"{view}.data.methods[{view}.state.method]")
        ratio, forces = np.asarray(m["force_ratio"][k]), np.asarray(m["forces"][k])
        prof = outcome.runs[page.evaluate(f"{view}.state.method")].timing.profile
        row = int(np.searchsorted(prof.t, m["t"][k] - 1e-9))
        np.testing.assert_allclose(ratio, np.abs(prof.forces[row]) / f_max, atol=5e-5)
        line = page.evaluate(HEX_LINE)
        np.testing.assert_allclose(line["color"], np.repeat(ratio[:6], 3), atol=1e-12)
        assert (line["cmin"], line["cmax"]) == (0, 1) and "|f| / f_max" in line["title"]
        assert "0.9 = cap (139.5 N)" in line["ticks"]
        # the readout: the frame's largest |f|, N, and its leg
        big = int(np.argmax(np.abs(forces)))
        most = page.evaluate(f"{view}.state.maxForce")
        assert most["leg"] == big + 1 and most["force"] == pytest.approx(abs(forces[big]))
        text = page.text_content("#status")
        assert f"max |f| {abs(forces[big]):.1f} N (leg {big + 1}, " in text, text
        # the switch as a user uses it: the stroke margins, their own scale and bar
        page.select_option("#colouring", "stroke")
        page.wait_for_function(f"{view}.state.colouring === 'stroke'", timeout=10_000)
        page.wait_for_timeout(500)
        line = page.evaluate(HEX_LINE)
        margins = np.asarray(m["margins"][k])
        np.testing.assert_allclose(line["color"], np.repeat(margins[:6], 3), atol=1e-12)
        assert line["cmin"] == pytest.approx(-1.0) and "stroke" in line["title"]
        tri = page.evaluate("Array.from(document.getElementById('robot').data[8].line.color)")
        np.testing.assert_allclose(tri, np.repeat(margins[6:], 3), atol=1e-12)
        assert f"max |f| {abs(forces[big]):.1f} N" in page.text_content("#status")
        # and back through hybridView
        page.evaluate(f"{view}.setColouring('force')")
        assert page.input_value("#colouring") == "force"
        np.testing.assert_allclose(
            page.evaluate(HEX_LINE)["color"], np.repeat(ratio[:6], 3), atol=1e-12
        )
        assert w.errors == [], w.errors
        assert w.network() == [], w.network()
    finally:
        w.close()
