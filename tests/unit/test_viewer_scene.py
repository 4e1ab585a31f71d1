"""Scene against a real (browserless) viser server: the map grows by chunks, never re-sent."""

from __future__ import annotations

import pytest
import viser
from brooks.viewer.scene import Scene
from brooks.viewer.state import RobotState, Snapshot

from brooks.messages import Truth


@pytest.fixture
def server():
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def snap(r: RobotState, version: int) -> Snapshot:
    return Snapshot(None, None, {"r0": r}, version)


def test_map_points_are_appended_as_chunks_and_a_new_epoch_starts_over(server):
    scene = Scene(server)
    r = RobotState("r0")
    r.truth = Truth(
        robot="r0", tick=1, t=0.1, x=1.0, y=2.0, theta=0.5, v=0, w=0, clearance=1.0, collided=False
    )
    r.points = [0.0, 0.0, 1.0, 1.0]
    r.n_points = 4
    scene.update(snap(r, 1), now=0.0)
    nodes, m = scene.robots["r0"], scene.map.maps["r0"]
    assert scene.chunks_sent == 1 and m.drawn == 4 and m.n_drawn == 2
    assert tuple(nodes.body.position) == (1.0, 2.0, 0.02)
    scene.update(snap(r, 2), now=1.0)  # nothing new: nothing sent
    assert scene.chunks_sent == 1
    r.points = r.points + [2.0, 2.0]
    r.n_points = 6
    scene.update(snap(r, 3), now=2.0)
    assert scene.chunks_sent == 2 and len(m.chunks) == 2 and m.drawn == 6
    old_frame = m.frame
    r.map_epoch += 1  # reset or resync: the old chunks go with their frame
    r.points, r.n_points = [5.0, 5.0], 2
    scene.update(snap(r, 4), now=3.0)
    m = scene.map.maps["r0"]
    assert m.frame is not old_frame and len(m.chunks) == 1 and m.drawn == 2


def test_layer_toggle_hides_the_layer_frame(server):
    scene = Scene(server)
    scene.set_visible("sonar", False)
    assert scene.layers["sonar"].visible is False
    assert scene.layers["true walls"].visible is True


def test_a_robot_the_state_no_longer_has_leaves_the_scene(server):
    scene = Scene(server)
    r0, r1 = RobotState("r0"), RobotState("r1")
    scene.update(Snapshot(None, None, {"r0": r0, "r1": r1}, 1))
    assert set(scene.robots) == {"r0", "r1"}
    scene.update(Snapshot(None, None, {"r0": r0}, 2))
    assert set(scene.robots) == {"r0"}
    scene.update(Snapshot(None, None, {"r0": r0, "r1": r1}, 3))  # and may come back
    assert set(scene.robots) == {"r0", "r1"}
