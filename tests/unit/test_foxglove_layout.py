"""docs/foxglove-layout.json names only what the bridge sends: its topics, with settings that
fit their schemas, and message paths whose fields the JSON schemas declare."""

from __future__ import annotations

import json
from pathlib import Path

from brooks.services.foxglove import translate as tr

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"
TOPICS = {**tr.WORLD_TOPICS, **{f"/r0/{s}": k for s, k in tr.ROBOT_TOPICS.items()}}


def layout() -> dict:
    return json.loads(LAYOUT.read_text())


def leaves(node) -> list[str]:
    """The panel ids of a mosaic tree."""
    if isinstance(node, str):
        return [node]
    return leaves(node["first"]) + leaves(node["second"])


def field_schema(path: str) -> dict:
    """The JSON schema of a message path ``/topic.a.b`` on a JSON topic (KeyError if absent)."""
    topic, _, fields = path.partition(".")
    schema = tr.JSON_SCHEMAS[TOPICS[topic]]
    for name in fields.split("."):
        schema = schema["properties"][name]
    return schema


def test_every_panel_of_the_mosaic_is_configured_3d_plot_and_table():
    lay = layout()
    panels = leaves(lay["layout"])
    assert sorted(panels) == sorted(lay["configById"])
    assert sorted(p.split("!")[0] for p in panels) == ["3D", "Plot", "Table"]


def test_the_3d_panel_shows_bridge_topics_with_settings_that_fit_their_schema():
    topics = layout()["configById"]["3D!brooks"]["topics"]
    assert set(topics) <= set(TOPICS)
    shown = {t for t, s in topics.items() if s["visible"]}
    assert {"/world/walls", "/r0/body", "/r0/sonar", "/r0/map/points", "/r0/map/lines"} <= shown
    for topic, settings in topics.items():
        if "pointSize" in settings:
            assert TOPICS[topic] == "PointCloud", topic
        if settings.get("type") == "arrow":
            assert TOPICS[topic] == "PoseInFrame", topic


def test_plot_and_table_paths_are_fields_of_the_json_schemas():
    config = layout()["configById"]
    for series in config["Plot!brooks"]["paths"]:
        assert field_schema(series["value"])["type"] == "number", series
    table = field_schema(config["Table!brooks"]["topicPath"])
    assert table["type"] == "array"
    assert {"name", "state", "winner"} <= set(table["items"]["properties"])
