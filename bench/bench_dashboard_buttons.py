"""Dashboard buttons, press to pending and press to result, in headless Chromium; prints
figures, asserts nothing.

Starts ``brooks up`` (locked, its own router, dashboard on loopback), opens the page in Debian's
Chromium (``brooks.viewer.browser``), and presses every control in turn for ``--rounds`` rounds:
pause / resume sim, kill / start wander, restart follow, reset sim, swap follow for cruise
and back. The times come from the page itself: a capture-phase ``pointerdown`` listener stamps the
press, a ``MutationObserver`` stamps the first DOM change whose text shows the button's pending
line (``pending: kill wander …``) and then its answer (``kill wander: ok …``), all on the page's
``performance.now()`` clock. The same request from Python on the operator's session (what the
CLI sends, without its process start) is timed beside them.

Usage: .venv/bin/python bench/bench_dashboard_buttons.py [--mode realtime|lockstep]
       [--rounds 3] [--hide-scene]
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from brooks.viewer.actions import Actions  # noqa: E402
from brooks.viewer.browser import HIDE_NOTICES, HIDE_SCENE, launch  # noqa: E402
from playwright.sync_api import sync_playwright  # noqa: E402

from brooks.procs import free_port  # noqa: E402
from tests.conftest import UpStack, wait_for  # noqa: E402

URL = re.compile(r"brooks viewer: (http://\S+)")

OBSERVER_JS = """() => {
  const B = window.__bench = {want: null, done: []};
  document.addEventListener('pointerdown', () => {
    if (B.want && B.want.press === null) B.want.press = performance.now(); }, true);
  const check = () => {
    const w = B.want; if (!w || w.press === null || w.result !== null) return;
    const text = document.body.textContent, now = performance.now();
    if (w.pending === null && text.includes(w.pendingText)) w.pending = now;
    if (new RegExp(w.resultRe).test(text)) { w.result = now; B.done.push(w); B.want = null; }
  };
  new MutationObserver(check).observe(
    document.body, {subtree: true, childList: true, characterData: true});
}"""
"""In-page stamps of press, first pending text and first answer text (page ms)."""

ARM_JS = """([pendingText, resultRe]) => {
  window.__bench.want = {pendingText, resultRe, press: null, pending: null, result: null}; }"""


def answer_re(label: str) -> str:
    """The answer line's pattern for a button: ``kill wander: ok …``, ``sim pause: refused``,
    ``swap follow: no supervisor answered``."""
    op, _, name = label.partition(" ")
    subject = f"sim {op}" if name == "sim" else f"{op} \\S+"
    return f"{subject}: (ok|refused|no |.*error)"


def press(page, label: str, timeout_s: float = 30.0) -> dict:
    """Press one button; its stamps in ms after the press (pending None if never shown)."""
    rx = answer_re(label)
    print(f"press {label}", flush=True)
    # an answer still showing from an earlier press (a notification) must go first
    page.wait_for_function(
        "(rx) => !new RegExp(rx).test(document.body.textContent)", arg=rx, timeout=30_000
    )
    page.evaluate(ARM_JS, [f"pending: {label}", rx])
    button = page.get_by_role("button", name=label, exact=True)
    button.wait_for(state="visible", timeout=timeout_s * 1000)
    # force: no wait for two equal animation frames (a software-GL page at load 30 draws one
    # every 1-2 s); still a real mouse press at the button's centre
    button.click(force=True, timeout=timeout_s * 1000)
    page.wait_for_function(
        "() => window.__bench.want === null", timeout=timeout_s * 1000, polling=50
    )
    w = page.evaluate("() => window.__bench.done[window.__bench.done.length - 1]")
    pending = None if w["pending"] is None else w["pending"] - w["press"]
    return {"label": label, "pending_ms": pending, "result_ms": w["result"] - w["press"]}


def choose(page, field: str, option: str) -> None:
    """Pick ``option`` in the dropdown labelled ``field``."""
    page.get_by_label(field, exact=True).first.click(force=True, timeout=60_000)
    page.get_by_role("option", name=option, exact=True).click(force=True, timeout=60_000)


def direct(stack: UpStack) -> dict[str, list[float]]:
    """The same requests from Python on the operator's session (ms), as the CLI sends them."""
    acts = Actions(stack.session, stack.keys)
    out: dict[str, list[float]] = {}
    for name, call in (
        ("sim pause", lambda: acts.sim("pause")),
        ("sim resume", lambda: acts.sim("resume")),
        ("kill wander", lambda: acts.behaviour("kill", "wander")),
        ("start wander", lambda: acts.behaviour("start", "wander")),
    ):
        for _ in range(3):
            t = time.monotonic()
            call()
            out.setdefault(name, []).append((time.monotonic() - t) * 1000)
            time.sleep(0.5)
    return out


def run(mode: str, rounds: int, hide_scene: bool) -> dict:
    """One stack, one page, every control ``rounds`` times; the raw stamps."""
    tmp = Path(tempfile.mkdtemp(prefix="bench_buttons_"))
    stack = UpStack(tmp, "--seed", "3", "--mode", mode, viewer_port=free_port())
    log = tmp / "logs" / "viewer.log"
    presses: list[dict] = []
    try:

        def url():
            m = URL.search(log.read_text(errors="replace")) if log.exists() else None
            return m.group(1) if m else None

        address = wait_for(url, timeout=90, what="the viewer's URL")
        with sync_playwright() as p:
            browser = launch(p)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(address, timeout=120_000)
            page.add_style_tag(content=HIDE_NOTICES)
            try:
                page.wait_for_selector("text=/winner: (avoid|follow|wander)/", timeout=180_000)
                page.wait_for_selector("text=/services: all \\d+ running/", timeout=60_000)
            except Exception:
                page.screenshot(path=str(tmp / "failed.png"))
                print(f"no live panel: see {tmp / 'failed.png'}", flush=True)
                raise
            if hide_scene:
                page.add_style_tag(content=HIDE_SCENE)
            page.evaluate(OBSERVER_JS)
            time.sleep(2.0)
            for k in range(rounds):
                try:
                    for label in ("pause sim", "resume sim", "kill wander", "start wander"):
                        presses.append(press(page, label))
                        time.sleep(1.0)
                    presses.append(press(page, "restart follow"))
                    time.sleep(1.0)
                    presses.append(press(page, "reset sim"))
                    time.sleep(2.0)
                    choose(page, "swap", "follow")
                    choose(page, "for", "cruise")
                    presses.append(press(page, "swap"))
                    page.wait_for_selector("role=button[name='kill cruise']", timeout=30_000)
                    time.sleep(1.0)
                    choose(page, "swap", "cruise")
                    choose(page, "for", "follow")
                    presses.append(press(page, "swap"))
                    page.wait_for_selector("role=button[name='kill follow']", timeout=30_000)
                    time.sleep(1.0)
                except Exception as exc:  # a step that timed out under load: report it
                    print(f"round {k + 1} stopped: {str(exc).splitlines()[0]}", flush=True)
                    break
            browser.close()
        cli = direct(stack)
    finally:
        stack.close()
    return {"mode": mode, "hide_scene": hide_scene, "presses": presses, "direct": cli}


def summary(out: dict) -> str:
    """One line per button: median and max press-to-pending and press-to-result (ms)."""
    lines = [f"mode {out['mode']}, scene {'hidden' if out['hide_scene'] else 'shown'}"]
    by: dict[str, list[dict]] = {}
    for p in out["presses"]:
        by.setdefault(p["label"], []).append(p)
    allp = [p["pending_ms"] for p in out["presses"] if p["pending_ms"] is not None]
    allr = [p["result_ms"] for p in out["presses"]]

    def fig(xs):
        return f"median {statistics.median(xs):6.0f} max {max(xs):6.0f}" if xs else "none"

    for label, ps in by.items():
        pend = [p["pending_ms"] for p in ps if p["pending_ms"] is not None]
        res = [p["result_ms"] for p in ps]
        lines.append(
            f"  {label:15s} n={len(ps)} pending ms {fig(pend)} | result ms {fig(res)}"
            f" | no pending seen {len(ps) - len(pend)}"
        )
    lines.append(f"  all presses     n={len(allr)} pending ms {fig(allp)} | result ms {fig(allr)}")
    for name, xs in out["direct"].items():
        lines.append(f"  direct {name:12s} ms {fig(xs)}")
    return "\n".join(lines)


def main(argv=None) -> int:
    """Parse the flags, run, print the summary (and the raw stamps with --json)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", default="realtime", choices=["realtime", "lockstep"])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--hide-scene", action="store_true", help="hide the 3D canvas (CSS)")
    ap.add_argument("--json", action="store_true", help="print every press's stamps too")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")
    out = run(args.mode, args.rounds, args.hide_scene)
    print(summary(out), flush=True)
    if args.json:
        print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
