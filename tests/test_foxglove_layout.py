"""foxglove/layout.json: every panel it shows is fed by a channel that a recording has.

The layout is checked against a real recording: the URDF layer's topic carries
``std_msgs/String``, every plotted message path names a recorded topic and a field index
that exists (or the layout's own user script's output, whose inputs are recorded topics).
"""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import pytest
from mcap.reader import make_reader

from cosim.loop import simulate, write_run
from cosim.scenario import Scenario

LAYOUT = Path(__file__).resolve().parents[1] / "foxglove" / "layout.json"
PATH_RE = re.compile(r"(/[A-Za-z0-9_/]+)\.([A-Za-z_]+)\[(\d+)\]")


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def _ros1_arrays(text: str) -> dict:
    """The fixed-size arrays of a ros1msg schema's top-level message, in the JSON schema's
    shape ({"properties": {field: {"maxItems": n}}}), e.g. `float64[3] tau`."""
    top = re.split(r"^=+$", text, maxsplit=1, flags=re.M)[0]
    return {"properties": {m.group(2): {"maxItems": int(m.group(1))}
                           for m in re.finditer(r"^\s*\w+\[(\d+)\]\s+(\w+)", top, re.M)}}


@pytest.fixture(scope="module", params=["ros1", "json"])
def recording(tmp_path_factory, request):
    result = simulate(Scenario(duration_s=0.1, via="python"), progress=False)
    path = write_run(result, tmp_path_factory.mktemp("layout") / "run.mcap",
                     encoding=request.param)
    summary = make_reader(io.BytesIO(path.read_bytes())).get_summary()
    topics = {}
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        topics[ch.topic] = (schema.name, json.loads(schema.data)
                            if schema.encoding == "jsonschema"
                            else _ros1_arrays(schema.data.decode()))
    return topics


def test_layout_panels_are_fed_by_the_recording(recording):
    layout = json.loads(LAYOUT.read_text())
    panels = _leaves(layout["layout"])
    assert set(panels) == set(layout["configById"])
    three_d = [p for p in panels if p.startswith("3D!")]
    assert len(three_d) == 1
    layers = layout["configById"][three_d[0]]["layers"].values()
    urdf = [layer for layer in layers if layer["layerId"] == "foxglove.Urdf"]
    assert [u["topic"] for u in urdf] == ["/robot_description"]
    assert urdf[0]["sourceType"] == "topic"
    assert recording["/robot_description"][0] == "std_msgs/String"
    for topic in layout["configById"][three_d[0]]["topics"]:
        assert topic in recording, topic

    scripts = layout["userNodes"].values()
    outputs = {}
    for script in scripts:
        src = script["sourceCode"]
        inputs = json.loads(re.search(r"inputs = (\[.*?\]);", src).group(1))
        assert all(t in recording for t in inputs), inputs
        outputs[re.search(r'output = "(.*?)";', src).group(1)] = src
    plotted = []
    for pid in panels:
        if not pid.startswith("Plot!"):
            continue
        for p in layout["configById"][pid]["paths"]:
            topic, field, index = PATH_RE.fullmatch(p["value"]).groups()
            plotted.append(p["value"])
            if topic in outputs:
                assert f"{field}:" in outputs[topic]
                continue
            schema = recording[topic][1]
            assert int(index) < schema["properties"][field]["maxItems"], p["value"]
    # e1-e3, the torques and the observer estimate are all there
    for wanted in ("errors.e[2]", "/control.tau[2]", "/observer.delta_hat[2]"):
        assert any(v.endswith(wanted) for v in plotted), wanted
