"""The viewer as a process (token, clean SIGTERM) and its feed joining a running stack late."""

from __future__ import annotations

import re
import signal
import threading
import time
import urllib.request

import pytest
from brooks.viewer.feed import ViewerNode
from brooks.viewer.state import StackState

from brooks import bus
from brooks.messages import MapSnapshot
from tests.conftest import wait_for

URL = re.compile(r"brooks viewer: (http://\S+)")


@pytest.mark.timeout(60)
def test_viewer_process_serves_holds_token_and_stops_on_sigterm(router, services, client):
    viewer = services.start("viewer", "viewer", "--port", "0")
    url = wait_for(
        lambda: (m := URL.search(viewer.log_text())) and m.group(1),
        timeout=30,
        what="the viewer's URL",
    )
    assert url.startswith("http://127.0.0.1:")
    with urllib.request.urlopen(url, timeout=5) as page:
        assert page.status == 200 and b"<html" in page.read(2000).lower()
    wait_for(
        lambda: "viewer" in bus.alive_names(client, router.keys.alive_all()),
        timeout=10,
        what="the viewer's liveliness token",
    )
    t0 = time.monotonic()
    viewer.proc.send_signal(signal.SIGTERM)
    code = viewer.proc.wait(10)
    assert code == 0, viewer.log_text()[-2000:]
    assert time.monotonic() - t0 < 5.0
    wait_for(
        lambda: "viewer" not in bus.alive_names(client, router.keys.alive_all()),
        timeout=5,
        what="the token to go",
    )


@pytest.mark.timeout(90)
def test_feed_joining_late_gets_world_info_and_the_whole_map(router, services, client):
    services.start("sim", "sim", "--map", "arena", "--seed", "2")
    services.start("mapper", "mapper", "--robot", "r0")
    keys = router.keys
    # the robot drives (cruise): standing still, the mapper skips every sweep after the first
    # (docs/mapper.md), and one sweep puts no point in the occupancy grid
    services.start("cruise", "behaviour", "cruise")
    services.start("arbiter", "arbiter")

    def snapshot_points():
        replies = bus.request(
            client,
            keys.map_snapshot("r0"),
            MapSnapshot(robot="r0", tick=0, seq=0, xy=[], lines=[]),
            MapSnapshot,
            timeout=1.0,
        )
        return replies and len(replies[0].xy) >= 20 and replies[0]

    first = wait_for(snapshot_points, timeout=40, what="the mapper to hold some points")
    state = StackState()
    feed = ViewerNode(client, keys, state, retry=0.2)
    stop = threading.Event()
    worker = threading.Thread(target=feed.run, args=(stop,), daemon=True)
    worker.start()
    try:

        def caught_up():
            snap = state.snapshot()
            r = snap.robots.get("r0")
            return (
                snap.world is not None
                and r is not None
                and r.info is not None
                and r.truth is not None
                and not r.needs_snapshot
                and r.n_points >= len(first.xy)
                and snap
            )

        snap = wait_for(caught_up, timeout=20, what="the feed to catch up")
    finally:
        stop.set()
        worker.join(5)
        feed.close()
    assert snap.world.walls and len(snap.world.walls) % 4 == 0
    assert len(snap.robots["r0"].info.sonar_x) == 16
    assert snap.robots["r0"].map_seq >= first.seq
    assert state.counts["bad_reply"] == 0


@pytest.mark.timeout(60)
def test_a_render_that_fails_every_frame_is_logged_a_few_times_and_survived(router, caplog):
    from brooks.viewer.app import Viewer, ViewerOptions

    with bus.open_session(router.bus) as session:
        viewer = Viewer(session, router.bus, ViewerOptions(port=0, rate=50.0))
        calls = []

        def broken(snap):
            calls.append(snap.version)
            raise ValueError("a drawing bug")

        viewer.scene.update = broken
        stop = threading.Event()
        loop = threading.Thread(target=viewer.run, args=(stop,), daemon=True)
        loop.start()
        try:
            for k in range(200):  # every message is a new version: a render each frame
                viewer.state.apply("k", MapSnapshot(robot="r0", tick=k, seq=k, xy=[], lines=[]))
                time.sleep(0.01)
            wait_for(lambda: viewer.render_failures >= 20, what="twenty failed renders")
            assert loop.is_alive()
        finally:
            stop.set()
            loop.join(5)
            viewer.close()
    logged = [r for r in caplog.records if "render failed" in r.getMessage()]
    assert 1 <= len(logged) <= 5 + viewer.render_failures // 100
    assert len(calls) == viewer.render_failures
