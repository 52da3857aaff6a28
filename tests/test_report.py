"""The demo report in a real browser: headless Chromium (Debian package; .ci/run installs it) opens the
page, every image and link must resolve, no console error may appear, and a screenshot is saved.
A config title full of markup must be shown as text."""
from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from drivetrain.report import build_demo

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
HOSTILE = '<script>console.error("xss")</script><img src=x onerror="console.error(1)"> & "quotes"'

HARNESS = """<!doctype html><html><body><iframe id="r" src="%s" style="width:1300px;height:900px"></iframe>
<script>
async function check() {
  const doc = document.getElementById("r").contentDocument;
  const out = {images: 0, bad_images: [], links: 0, bad_links: [], scripts: doc.scripts.length,
               title_text: [...doc.querySelectorAll("h2")].map(h => h.textContent)};
  for (const img of doc.images) {
    out.images += 1;
    const ok = await new Promise(res => { const i = new Image(); i.onload = () => res(i.naturalWidth > 0);
                                          i.onerror = () => res(false); i.src = img.src; });
    if (!ok) out.bad_images.push(img.getAttribute("src"));
  }
  for (const a of doc.querySelectorAll("a[href]")) {
    const href = a.getAttribute("href");
    if (href.startsWith("#")) { if (!doc.getElementById(href.slice(1))) out.bad_links.push(href); continue; }
    out.links += 1;
    const ok = await new Promise(res => { const x = new XMLHttpRequest(); x.open("GET", a.href);
      x.onload = () => res(x.response !== null && x.response.length > 0); x.onerror = () => res(false); x.send(); });
    if (!ok) out.bad_links.push(href);
  }
  const pre = document.createElement("pre");
  pre.id = "result";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
}
document.getElementById("r").onload = check;
</script></body></html>"""


def _chromium(args, timeout=120):
    return subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
                           "--v=0", "--allow-file-access-from-files", *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A demo report of three quick examples and one whose title is hostile markup."""
    src = tmp_path_factory.mktemp("examples")
    for name in ("uncertain_2dof.toml", "mgbox_analytic.toml", "pmg_prototype.toml"):
        shutil.copy(EXAMPLES / name, src / name)
    text = (EXAMPLES / "mgbox_analytic.toml").read_text()
    text = re.sub(r'^title = .*$', "title = " + json.dumps(HOSTILE), text, flags=re.M)
    (src / "zz_hostile.toml").write_text(text)
    out = tmp_path_factory.mktemp("demo") / "demo"
    build_demo(out, src, quick=True)
    return out


def test_report_escapes_text(report):
    """The hostile title is in the page as escaped text, never as markup."""
    page = (report / "index.html").read_text()
    assert "<script>console.error" not in page and "onerror=\"console" not in page
    assert "&lt;script&gt;console.error(&#34;xss&#34;)&lt;/script&gt;" in page


@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("DRIVETRAIN_BROWSER_TEST"),
                    reason="no Chromium here (.ci/run installs it and sets DRIVETRAIN_BROWSER_TEST)")
def test_report_in_headless_chromium(report, tmp_path):
    """Chromium loads the page: every image decodes, every link (data, configs, figures, anchors)
    resolves, no console error, the hostile title shows as text; a screenshot is kept."""
    assert CHROMIUM, "DRIVETRAIN_BROWSER_TEST is set but Chromium is not installed"
    harness = report / "harness.html"
    harness.write_text(HARNESS % "index.html")
    r = _chromium(["--virtual-time-budget=20000", "--dump-dom", harness.as_uri()])
    log = r.stderr
    found = re.search(r'<pre id="result">(.*?)</pre>', r.stdout, re.S)
    assert found, (r.stdout[-2000:], log[-3000:])
    res = json.loads(html.unescape(found.group(1)))
    assert res["images"] >= 10 and res["bad_images"] == [], res
    assert res["links"] >= 10 and res["bad_links"] == [], res
    assert res["scripts"] == 0                      # the report runs no script of its own, the title none
    assert any(HOSTILE in t for t in res["title_text"])
    console = [ln for ln in log.splitlines() if "CONSOLE" in ln]
    assert console == [], console
    shot = report / "screenshot.png"
    r = _chromium(["--window-size=1300,2400", f"--screenshot={shot}", "--virtual-time-budget=5000",
                   (report / "index.html").as_uri()])
    assert shot.is_file() and shot.stat().st_size > 20_000, r.stderr[-2000:]
    shutil.copy(shot, Path(os.environ.get("DRIVETRAIN_SCREENSHOT_DIR", tmp_path)) / "report_screenshot.png")
