"""Write docs/view.png: `dlgjk view --demo` at a colliding state, in headless chromium.

    PYTHONPATH=. python tools/screenshot_view.py [--state 330] [--out docs/view.png]

Serves four_arm's demo path in-process (`viewer.Viewer` on a free loopback port), opens
it in Debian's chromium through playwright (software WebGL), moves the panel's state
box to `--state`, waits for the frame, and saves the page as a palette PNG.
Needs the `view` and `test` extras and /usr/bin/chromium.
"""

from __future__ import annotations

import argparse
import io
import pathlib
import re
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tests.test_view import CHROMIUM, CHROMIUM_ARGS  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--state", type=int, default=330, help="demo path state to show")
    parser.add_argument("--out", default=str(ROOT / "docs" / "view.png"))
    parser.add_argument("--size", default="1200x720", help="browser viewport, WxH pixels")
    args = parser.parse_args()

    import numpy as np
    from PIL import Image
    from playwright.sync_api import sync_playwright

    import dlgjk_jax
    from dlgjk_jax._src.files import atomic_write
    from dlgjk_jax._src.tools.viewer import Viewer, scene_state

    robot = dlgjk_jax.load_robot("four_arm")
    q = dlgjk_jax.demo_path(robot).astype(np.float32)
    viewer = Viewer(robot, scene_state(robot, q), host="127.0.0.1", port=0, title="demo path")
    width, height = (int(x) for x in args.size.split("x"))
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": width, "height": height})
            page.goto(viewer.url)
            page.get_by_text(re.compile(r"^state \d+/\d+")).wait_for(timeout=60_000)
            slider_id = page.locator("label", has_text="state").get_attribute("for")
            box = page.locator(f'[id="{slider_id}"]')
            number = box.locator("xpath=..").locator("input.mantine-NumberInput-input")
            number.fill(str(args.state))
            number.press("Enter")
            page.get_by_text(re.compile(rf"^state {args.state}/")).wait_for(timeout=10_000)
            close = page.locator(".mantine-Notification-closeButton")
            if close.count():  # "software WebGL rendering detected"
                close.first.click()
            time.sleep(3)  # a few frames after the switch
            png = page.screenshot()
            browser.close()
    finally:
        viewer.stop()
    image = Image.open(io.BytesIO(png)).convert("RGB").quantize(colors=128)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", optimize=True)
    atomic_write(args.out, buffer.getvalue())
    print(f"wrote {args.out} ({len(buffer.getvalue()) // 1024} KB)")


if __name__ == "__main__":
    main()
