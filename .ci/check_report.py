"""CI: render a shipped bundle's report.html in headless Chromium and check that the page
is not blank, that every image loads and that the design table is there.

The page is loaded through a copy in a temporary folder whose <base> is the bundle (so
its relative links resolve) with one script added that, after load, writes each image's
state into the DOM; Chromium's --dump-dom prints that DOM. The screenshot (PNG) must show
more than a blank page. Usage: python .ci/check_report.py BUNDLE [PNG]
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--allow-file-access-from-files", "--virtual-time-budget=20000"]
PROBE = """<script>window.addEventListener("load", () => {
  const imgs = [...document.images];
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src);
  const d = document.createElement("pre"); d.id = "ci-probe";
  d.textContent = `images ${imgs.length} broken ${bad.length} ${bad.join(" ")}`;
  document.body.appendChild(d);
});</script>"""


def main(bundle: Path, png: Path) -> int:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        print("check_report: no chromium on PATH", file=sys.stderr)
        return 1
    html = (bundle / "report.html").read_text(encoding="utf-8")
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "report.html"
        base = f'<base href="{bundle.resolve().as_uri()}/">'
        page.write_text(html.replace("<head>", f"<head>{base}", 1).replace(
            "</body>", f"{PROBE}</body>", 1), encoding="utf-8")
        profile = [f"--user-data-dir={tmp}/profile"]
        dom = subprocess.run([browser, *FLAGS, *profile, "--dump-dom", page.as_uri()],
                             capture_output=True, text=True, timeout=120).stdout
        subprocess.run([browser, *FLAGS, *profile, "--window-size=1200,2400",
                        f"--screenshot={png.resolve()}", page.as_uri()],
                       capture_output=True, timeout=120, check=True)
    m = re.search(r"images (\d+) broken (\d+)(.*)</pre>", dom)
    if m is None:
        print("check_report: the page did not load (no probe in the DOM)", file=sys.stderr)
        return 1
    n, broken = int(m.group(1)), int(m.group(2))
    img = mpimg.imread(png)
    start = dom.find('id="design-table"')
    rows = dom[start:dom.find("</table>", start)].count("<tr>") if start >= 0 else 0
    ok = {"images": n > 0 and broken == 0, "design table": rows > 4,  # header + designs
          "not blank": float(np.std(img[..., :3])) > 0.02}
    print(f"check_report: {bundle}: {n} images, {broken} broken{m.group(3)}; "
          + ", ".join(f"{k}: {'ok' if v else 'FAILED'}" for k, v in ok.items()))
    return 0 if all(ok.values()) else 1


if __name__ == "__main__":
    args = sys.argv[1:]
    sys.exit(main(Path(args[0]), Path(args[1] if len(args) > 1 else "report.png")))
