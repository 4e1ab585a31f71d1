"""The dashboard's controls and panel in Debian's headless Chromium over one real open stack
(``brooks up --insecure``, its own router, real time), checked in order on one page:

1. a user behaviour (run in this process, a 60-character state) keeps the behaviour table
   inside the panel (its cells' bounding boxes end within the buttons' width), its full state
   shown under the table;
2. "kill wander" shows ``pending: kill wander …`` first and then its answer (the order, stamped
   in the page by a MutationObserver; no wall-clock threshold);
3. the user behaviour stops: its row is greyed "removed", then leaves the table;
4. "pause sim": the winner and command say ``stale N s (sim paused)``; "resume sim" clears it.

The fading trail is checked in tests/unit/test_viewer_trail.py only: read back from viser's
canvas (toDataURL) its newest colour was not found within 300 s (2026-12-21, load 4-11), and
page.screenshot timed out at 180 s at load 30+; left to do.

Speed figures are bench/bench_dashboard_buttons.py's, not this test's.
"""

from __future__ import annotations

import re
import threading

import playwright.sync_api as playwright_api  # a dev dependency: never skipped
import pytest
from brooks.services.behaviours.runner import BehaviourNode
from brooks.viewer.browser import HIDE_NOTICES, HIDE_SCENE, launch

from brooks import bus, node
from brooks.behaviour import Behaviour
from brooks.messages import ArbiterStatus, Odom, Sonar
from brooks.procs import free_port
from tests.conftest import UpStack, wait_for

URL = re.compile(r"brooks viewer: (http://\S+)")
LONG = "WAITING_FOR_A_CONDITION_WITH_A_VERY_LONG_NAME_0123456789ABCD"
"""A 60-character state."""

ORDER_JS = """(label) => {
  const B = window.__order = {events: []};
  const check = () => {
    const text = document.body.textContent;
    const last = B.events[B.events.length - 1];
    if (text.includes('pending: ' + label) && last !== 'pending') B.events.push('pending');
    if (new RegExp(label + ': (ok|refused)').test(text) && last !== 'answer')
      B.events.push('answer');
  };
  new MutationObserver(check).observe(
    document.body, {subtree: true, childList: true, characterData: true});
}"""
"""Records, in the order the page shows them, the pending line and the answer of ``label``."""


class LongState(Behaviour):
    """A user behaviour with no opinion and a 60-character state."""

    name = "longstate"
    priority = 5

    def update(self, obs):
        """No opinion; the state is all it shows."""
        self.state = LONG
        return None


def run_behaviour(stack: UpStack, stop: threading.Event) -> None:
    """LongState as ``brooks behaviour`` runs one (the runner's node, on this test's session)
    until ``stop``; its liveliness tokens go with it."""
    keys = stack.keys
    behaviour = LongState()
    bnode = BehaviourNode(behaviour, "r0")
    sensors = bus.Inbox((Odom, Sonar), name="longstate.r0", on_message=bnode)
    verdicts = bus.Inbox(ArbiterStatus, name="longstate.r0", on_message=bnode)
    subs, info = bus.join_robot(stack.session, keys, "r0", sensors, stop)
    if info is None:
        return
    behaviour.setup(info)
    bnode.start(info, bus.publisher(stack.session, keys.desire("r0", behaviour.name)))
    subs.append(stack.session.declare_subscriber(keys.arbiter_status("r0"), verdicts))
    alive = (keys.alive("longstate.r0"), keys.alive_behaviour("r0", behaviour.name))
    with node.tokens(stack.session, *alive):
        stop.wait()
        bnode.close()
    for sub in subs:
        sub.undeclare()


def row_js(name: str) -> str:
    """JS: the text of the behaviour table row of ``name`` (cut to 14 in the table), or ''."""
    return f"""() => ([...document.querySelectorAll('tr')].find(
        tr => tr.innerText.trim().startsWith({name!r})) ?? {{innerText: ''}}).innerText"""


@pytest.mark.timeout(900)
def test_controls_pending_then_answer_removed_rows_stale_values_and_long_states(tmp_path):
    stack = UpStack(tmp_path, "--seed", "3", "--insecure", viewer_port=free_port())
    stop = threading.Event()
    user = threading.Thread(target=run_behaviour, args=(stack, stop), daemon=True)
    log = tmp_path / "logs" / "viewer.log"
    try:

        def url():
            m = URL.search(log.read_text(errors="replace")) if log.exists() else None
            return m.group(1) if m else None

        address = wait_for(url, timeout=90, what="the viewer's URL in its log")
        with playwright_api.sync_playwright() as p:
            browser = launch(p)
            try:
                page = browser.new_page(viewport={"width": 1400, "height": 900})
                drive(page, address, user)
                stop.set()  # 3. the user behaviour goes
                removed(page)
                paused(page)
            finally:
                browser.close()
        assert stack.proc.poll() is None, stack.log_path.read_text()[-2000:]
    finally:
        stop.set()
        if user.is_alive():
            user.join(10)
        stack.close()


def drive(page, address: str, user: threading.Thread) -> None:
    """Steps 1-2: the long state's table, pending then answer."""
    page.goto(address, timeout=120_000)
    page.add_style_tag(content=HIDE_NOTICES)
    page.wait_for_selector("text=/winner: (avoid|follow|wander)/", timeout=120_000)
    # the panel steps first, with the software-GL scene hidden so clicks are not held up by it
    page.add_style_tag(content=HIDE_SCENE)
    # 1. a 60-character state keeps the table inside the panel
    user.start()
    page.wait_for_function(f"() => ({row_js('longstate')})().includes('alive')", timeout=60_000)
    assert LONG in page.inner_text("body")  # in full, under the table
    boxes = page.evaluate(
        """() => {
          const b = [...document.querySelectorAll('button')].find(
              b => b.innerText.trim() === 'pause sim').getBoundingClientRect();
          const cells = [...document.querySelectorAll('td, th')].map(
              c => c.getBoundingClientRect());
          return {left: b.left, right: b.right, cells: cells.map(c => [c.left, c.right])};
        }"""
    )
    assert boxes["cells"], "no table cells"
    lo, hi = boxes["left"] - 2, boxes["right"] + 2
    outside = [c for c in boxes["cells"] if c[0] < lo or c[1] > hi]
    assert not outside, f"cells beyond the panel ({lo:.0f}..{hi:.0f} px): {outside}"
    # 2. pending, then the answer, in that order
    page.evaluate(ORDER_JS, "kill wander")
    kill = page.get_by_role("button", name="kill wander", exact=True)
    kill.wait_for(state="visible", timeout=30_000)
    kill.click(force=True)  # a real press; no wait for two equal animation frames
    page.wait_for_function(
        "() => window.__order.events.includes('answer')", timeout=60_000, polling=50
    )
    events = page.evaluate("() => window.__order.events")
    assert events[:2] == ["pending", "answer"], events
    assert re.search(r"kill wander: ok .* · \d+\.\d\d s", page.inner_text("body"))
    page.wait_for_function(f"() => ({row_js('wander')})().includes('dead')", timeout=30_000)


def removed(page) -> None:
    """Step 3: the stopped user behaviour is greyed "removed", then leaves the table."""
    page.wait_for_function(f"() => ({row_js('longstate')})().includes('removed')", timeout=60_000)
    grey = page.evaluate(
        """() => [...document.querySelectorAll('tr')].find(
              tr => tr.innerText.trim().startsWith('longstate'))
              .querySelector('span').style.color"""
    )
    assert grey in ("rgb(153, 153, 153)", "#999"), grey
    page.wait_for_function(f"() => ({row_js('longstate')})() === ''", timeout=60_000)
    assert LONG not in page.inner_text("body")


def paused(page) -> None:
    """Step 4: a paused sim's winner and command say how old they are; resuming clears it."""
    pause = page.get_by_role("button", name="pause sim", exact=True)
    pause.click(force=True)
    page.wait_for_selector("text=/sim pause: ok/", timeout=60_000)
    page.wait_for_function(
        """() => { const t = document.body.innerText;
               return /winner: \\S+ · tick \\d+ · stale \\d+\\.\\d s \\(sim paused\\)/.test(t)
                 && /command: .* · stale \\d+\\.\\d s \\(sim paused\\)/.test(t); }""",
        timeout=60_000,
    )
    page.get_by_role("button", name="resume sim", exact=True).click(force=True)
    page.wait_for_selector("text=/sim resume: ok/", timeout=60_000)
    page.wait_for_function(
        "() => !/winner: [^\\n]*stale/.test(document.body.innerText)", timeout=60_000
    )
