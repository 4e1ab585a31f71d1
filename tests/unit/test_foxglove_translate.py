"""The Foxglove bridge's pure parts: shapes (geometry into Foxglove messages, SI units) and the
Translator (Brooks messages in, topics, schemas and log times out; drops counted)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from brooks.services.foxglove import shapes
from brooks.services.foxglove import translate as tr
from conftest import status_at, truth_at
from foxglove.messages import FrameTransform, PointCloud, PoseInFrame, SceneUpdate
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from brooks.messages import MapLines, MapPoints, MapSnapshot, Pose, Sonar, WorldInfo
from brooks.robots import PEOPLEBOT

WORLD = WorldInfo("arena", [0.0, 0.0, 4.0, 0.0, 4.0, 0.0, 4.0, 3.0], [1.0, 1.0], ["r0"], 0.1, "x")


class Clock:
    """A wall clock the test moves (the epoch gates' ``quiet_s`` rule)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def translator(cloud_period: float = tr.CLOUD_PERIOD) -> tr.Translator:
    t = tr.Translator(cloud_period, clock=Clock())
    t.feed("w", WORLD)
    t.feed("i", PEOPLEBOT.info("r0"))
    return t


def points(seq: int, n: int = 2, epoch: int = 3, tick: int | None = None) -> MapPoints:
    tick = seq if tick is None else tick
    xy = [float(v) for i in range(n) for v in (seq, i)]
    return MapPoints(robot="r0", tick=tick, t=tick * 0.1, seq=seq, xy=xy, epoch=epoch)


_CLASSES: dict[str, type] = {}


def proto(msg):
    """A foxglove.messages object (opaque from Python) decoded with its own protobuf schema."""
    schema = type(msg).get_schema()
    cls = _CLASSES.get(schema.name)
    if cls is None:
        pool = descriptor_pool.DescriptorPool()
        for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
            pool.Add(fd)
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
        _CLASSES[schema.name] = cls
    return cls.FromString(msg.encode())


def topics(outs) -> list[str]:
    return [o.topic for o in outs]


def test_time_is_sim_time_in_ns_and_never_negative():
    assert shapes.nanos(1.25) == 1_250_000_000 and shapes.nanos(-3.0) == 0
    ts = proto(shapes.pose_in_frame(12.3, 0.0, 0.0, 0.0)).timestamp
    assert (ts.seconds, ts.nanos) == (12, 300_000_000)


def test_yaw_is_a_unit_quaternion_about_z():
    q = proto(shapes.yaw(math.pi / 2))
    assert (q.x, q.y) == (0.0, 0.0)
    assert q.z == pytest.approx(math.sqrt(0.5)) and q.w == pytest.approx(math.sqrt(0.5))


def test_cloud_packs_xyz_float32_at_the_layer_height():
    pc = proto(shapes.cloud(1.0, [1.0, 2.0, 3.0, 4.0]))
    assert pc.point_stride == 12 and [f.name for f in pc.fields] == ["x", "y", "z"]
    xyz = np.frombuffer(pc.data, dtype="<f4").reshape(-1, 3)
    z = np.float32(shapes.POINT_Z)
    assert xyz.tolist() == [[1.0, 2.0, z], [3.0, 4.0, z]]


def test_segments_drop_an_incomplete_tail():
    line = proto(shapes.segments([0, 0, 1, 0, 9, 9], 0.0, 0.01, shapes.WALL_COLOR))
    assert [(p.x, p.y) for p in line.points] == [(0.0, 0.0), (1.0, 0.0)]


def test_world_and_info_give_walls_points_and_the_body():
    t = tr.Translator()
    outs = t.feed("w", WORLD)
    assert topics(outs) == ["/world/walls", "/world/points"]
    assert isinstance(outs[0].message, SceneUpdate)
    walls = proto(outs[0].message)
    assert walls.entities[0].id == "walls"
    assert len(walls.entities[0].lines[0].points) == 4  # two segments
    [body] = t.feed("i", PEOPLEBOT.info("r0"))
    assert body.topic == "/r0/body" and body.latched
    entity = proto(body.message).entities[0]
    assert entity.frame_id == "r0/base_link" and entity.frame_locked
    assert entity.cylinders[0].size.x == pytest.approx(2 * PEOPLEBOT.radius)


def test_topics_of_announces_each_robot_topic_with_its_schema():
    declared = tr.topics_of(PEOPLEBOT.info("r0"))
    assert declared["/r0/truth"] == "PoseInFrame" and declared["/r0/arbiter"] in tr.JSON_SCHEMAS
    assert len(declared) == len(tr.ROBOT_TOPICS)
    assert "/world/points" in tr.topics_of(WORLD)
    bare = WorldInfo("w", [], [], ["r0"], 0.1, "x")
    assert set(tr.topics_of(bare)) == {"/tf", "/world/walls"}  # no points: no topic
    assert tr.topics_of(truth_at(1)) == {}


def test_truth_becomes_a_transform_a_pose_and_a_json_row_at_its_sim_time():
    t = translator()
    outs = t.feed("k", truth_at(7, x=1.5))
    assert topics(outs) == ["/tf", "/r0/truth", "/r0/truth/state"]
    assert {o.log_time for o in outs} == {700_000_000}
    assert isinstance(outs[0].message, FrameTransform)
    assert isinstance(outs[1].message, PoseInFrame)
    tf, pose, row = proto(outs[0].message), proto(outs[1].message), outs[2].message
    assert tf.child_frame_id == "r0/base_link"
    assert tf.parent_frame_id == "world" and tf.translation.x == 1.5
    assert pose.pose.position.x == 1.5 and pose.frame_id == "world"
    assert outs[2].kind == "brooks.Truth" and json.loads(json.dumps(row))["x"] == 1.5


def test_the_dead_reckoned_pose_has_its_own_frame():
    t = translator()
    outs = t.feed("k", Pose("r0", 3, 0.3, 0.2, 0.1, 0.5, epoch=3))
    assert topics(outs) == ["/tf", "/r0/map/pose"]
    tf = proto(outs[0].message)
    assert tf.child_frame_id == "r0/dead_reckoned"
    assert tf.rotation.z == pytest.approx(math.sin(0.25))


def test_sonar_is_one_arrow_per_transducer_red_for_an_echo():
    t = tr.Translator()
    sonar = Sonar("r0", 1, 0.1, [1.0] + [5.0] * 15, 5.0, epoch=3)
    assert t.feed("s", sonar) == [] and t.counts["sonar_no_info"] == 1  # no transducer poses yet
    info = PEOPLEBOT.info("r0")
    t.feed("i", info)
    [out] = t.feed("s", sonar)
    entity = proto(out.message).entities[0]
    arrows = entity.arrows
    assert len(arrows) == 16 and entity.frame_id == "r0/base_link"
    assert arrows[0].color.r == pytest.approx(0.9) and arrows[0].color.a == pytest.approx(0.9)
    assert arrows[1].color.a == pytest.approx(0.25)  # no echo: faint grey
    assert arrows[0].shaft_length + arrows[0].head_length == pytest.approx(1.0)
    assert arrows[0].pose.position.x == pytest.approx(info.sonar_x[0])


def test_arbiter_status_is_a_plain_json_row_per_tick():
    t = translator()
    [out] = t.feed("a", status_at(4, [("avoid", 100), ("wander", 10)], winner="avoid"))
    assert out.topic == "/r0/arbiter" and out.kind == "brooks.ArbiterStatus"
    row = json.loads(json.dumps(out.message))
    assert row["winner"] == "avoid" and [b["name"] for b in row["behaviours"]] == [
        "avoid",
        "wander",
    ]
    assert [b["winner"] for b in row["behaviours"]] == [True, False]
    assert row["cmd"]["v"] == 0.2 and row["cmd"]["heading"] is None


def test_a_cloud_is_sent_at_most_once_a_period_and_flushed_at_the_end():
    t = translator(cloud_period=2.0)
    sent = [o for k in range(50) for o in t.feed("p", points(k, tick=k)) if "points" in o.topic]
    # batches at t = 0.0 .. 4.9 s: sends at 0.0, 2.0, 4.0
    assert [o.log_time for o in sent] == [0, 2_000_000_000, 4_000_000_000]
    assert len(proto(sent[-1].message).data) == 12 * 2 * 41  # every point so far
    [last] = t.flush()
    assert isinstance(last.message, PointCloud)
    assert len(proto(last.message).data) == 12 * 2 * 50
    assert t.flush() == []  # nothing new


def test_duplicate_and_other_run_batches_are_counted_and_dropped():
    t = translator(cloud_period=0.0)
    assert len(t.feed("p", points(0))) == 1
    assert t.feed("p", points(0)) == [] and t.counts["map_dup"] == 1
    assert len(t.feed("p", points(1))) == 1
    assert t.feed("p", points(2, epoch=9, tick=200)) == []  # another run, well into it
    assert t.counts["map_old"] == 1


def test_the_cloud_outlives_a_reset_and_a_new_map_starts_it_over():
    t = translator(cloud_period=0.0)
    t.feed("p", points(0))
    t.feed("l", MapLines("r0", 1, 0.1, [0.0, 0.0, 1.0, 0.0], epoch=3))
    [kept] = t.feed("p", points(1, epoch=4, tick=0))  # a reset: same map, next batch
    assert len(proto(kept.message).data) == 12 * 4
    outs = t.feed("p", points(0, epoch=4, tick=2))  # batch 0 again: the mapper's new map
    assert topics(outs) == ["/r0/map/lines", "/r0/map/points"]
    assert list(proto(outs[0].message).entities[0].lines[0].points) == []  # the old lines cleared
    assert len(proto(outs[1].message).data) == 12 * 2 and t.points == 2


def test_map_points_are_capped_over_all_robots(monkeypatch):
    monkeypatch.setattr(tr, "MAX_MAP_POINTS", 5)
    t = translator(cloud_period=0.0)
    t.feed("p", points(0, n=4))
    assert t.feed("p", points(1, n=2)) == [] and t.counts["map_full"] == 1
    assert len(t.feed("p", points(2, n=1))) == 1 and t.points == 5


def test_a_snapshot_replaces_a_smaller_cloud_and_brings_the_lines():
    t = translator(cloud_period=0.0)
    t.feed("p", points(0))
    snap = MapSnapshot("r0", 20, 6, [0.5] * 20, [0.0, 0.0, 2.0, 2.0], epoch=3)
    outs = t.feed("s", snap)
    assert topics(outs) == ["/r0/map/points", "/r0/map/lines"]
    assert outs[0].log_time == 2_000_000_000  # tick * dt
    assert len(proto(outs[0].message).data) == 12 * 10 and t.points == 10
    assert t.feed("s", MapSnapshot("r0", 20, 6, [], [], epoch=3)) == []  # not newer
    assert t.feed("p", points(5)) == [] and t.counts["map_dup"] == 1  # the snapshot held it


def test_messages_without_use_are_counted_not_bridged():
    t = tr.Translator()
    assert t.feed("x", MapSnapshot("r0", 0, -1, [], [], epoch=0)) == []
    assert t.feed("x", object()) == [] and t.counts["ignored"] == 1
