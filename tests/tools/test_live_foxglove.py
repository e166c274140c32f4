"""``uavtrack live`` seen by a real client of the Foxglove WebSocket protocol, as the app would see it.

The viewer (tests/live/js/viewer.mjs) runs under Node with the npm packages the Foxglove app uses:
``@foxglove/ws-protocol`` (FoxgloveClient over the ``foxglove.sdk.v1`` subprotocol) to connect and
subscribe, ``@foxglove/rosmsg`` to parse the ros2msg schemas and ``@foxglove/rosmsg2-serialization`` to
decode the CDR messages. They are installed by ``npm ci`` into tests/live/js/node_modules (pinned by its
package-lock.json) the first time; without Node these tests are skipped with how to get it.
"""

from __future__ import annotations

import array
import json
import math
import re
import shutil
import socket
import subprocess
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest

from conftest import UAVTRACK, publisher_args
from uavtrack_bringup.paths import foxglove_layout
from uavtrack_msgs_py import topics
from uavtrack_tools.bag import iter_messages
from uavtrack_tools.ros.msgdefs import schema_text
from uavtrack_tools.run.live import live_node_name

ROOT = Path(__file__).resolve().parents[2]
VIEWER_DIR = ROOT / "tests" / "live" / "js"
RUN_SYSTEM = ROOT / "scripts" / "run_system.py"
NPM_DEADLINE_S = 300
DEADLINE_S = 60.0
STEPS, UAVS = 30, 2
LISTENING = re.compile(r"listening on ws://([\d.]+):(\d+)")


@pytest.fixture(scope="module")
def viewer_js() -> Path:
    """tests/live/js/viewer.mjs with its npm packages installed (``npm ci``, once per lock file)."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("Node.js and npm are needed for the live viewer tests: install them (Debian/Ubuntu: "
                    "'apt-get install nodejs npm', or a release from nodejs.org, Node >= 18), then rerun; "
                    "the packages install by themselves into tests/live/js/node_modules")
    installed = VIEWER_DIR / "node_modules" / ".package-lock.json"
    lock = VIEWER_DIR / "package-lock.json"
    if not installed.is_file() or installed.stat().st_mtime < lock.stat().st_mtime:
        result = subprocess.run([npm, "ci", "--no-audit", "--no-fund"], cwd=VIEWER_DIR, capture_output=True,
                                text=True, timeout=NPM_DEADLINE_S)
        assert result.returncode == 0, f"npm ci in {VIEWER_DIR} failed:\n{result.stdout}\n{result.stderr}"
    return VIEWER_DIR / "viewer.mjs"


class Viewer:
    """The Node viewer's JSON lines, as they come (a ``processes`` child)."""

    def __init__(self, process):
        self.process = process

    @property
    def events(self) -> list[dict]:
        return [json.loads(line) for line in list(self.process.lines) if line.startswith("{")]

    def of(self, op: str) -> list[dict]:
        return [event for event in self.events if event["op"] == op]

    def messages(self, topic: str) -> list[dict]:
        return [event for event in self.of("message") if event["topic"] == topic]

    def wait_until(self, condition, what, timeout: float = DEADLINE_S) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline or self.process.popen.poll() is not None:
                what = what() if callable(what) else what
                raise AssertionError(f"viewer: {what} not seen within {timeout} s; its output:\n"
                                     + self.process.output[-4000:])
            time.sleep(0.05)


def start_viewer(processes, viewer_js, url: str, env, retry_s: float = 0) -> Viewer:
    args = ["node", viewer_js, url] + (["--retry", retry_s] if retry_s else [])
    return Viewer(processes(args, env))


def start_live(processes, env, *options):
    """``uavtrack live --port 0 ...``; returns (process, ws URL) once it listens."""
    live = processes(UAVTRACK + ["live", "--port", "0", *map(str, options)], env)
    live.wait_for(LISTENING.search, timeout=DEADLINE_S)
    host, port = next(LISTENING.search(line) for line in live.lines if LISTENING.search(line)).groups()
    return live, f"ws://{host}:{port}"


def plain(value):
    """An rclpy message as plain data: messages as dicts of their fields, sequences as lists, bytes as ints."""
    if hasattr(value, "get_fields_and_field_types"):
        return {name: octet(getattr(value, name)) if kind == "octet" else plain(getattr(value, name))
                for name, kind in value.get_fields_and_field_types().items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, (bytes, bytearray, array.array)):
        return list(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    return value


def octet(value: bytes) -> int:
    """A ``byte`` field: rclpy gives a bytes object of length 1, the CDR readers a number."""
    return value[0]


def assert_same(decoded, expected, where: str) -> None:
    """The viewer's decoded value equals the bag's, exactly (64-bit integers come as decimal strings)."""
    if isinstance(expected, dict):
        assert isinstance(decoded, dict) and decoded.keys() == expected.keys(), f"{where}: {decoded!r} != {expected!r}"
        for key in expected:
            assert_same(decoded[key], expected[key], f"{where}.{key}")
    elif isinstance(expected, list):
        assert isinstance(decoded, list) and len(decoded) == len(expected), f"{where}: {decoded!r} != {expected!r}"
        for i, (d, e) in enumerate(zip(decoded, expected)):
            assert_same(d, e, f"{where}[{i}]")
    elif isinstance(expected, bool) or isinstance(expected, str):
        assert decoded == expected, f"{where}: {decoded!r} != {expected!r}"
    elif isinstance(expected, int):
        assert int(decoded) == expected, f"{where}: {decoded!r} != {expected!r}"
    elif isinstance(expected, float) and not math.isfinite(expected):
        assert str(decoded) == ("NaN" if math.isnan(expected) else str(expected).replace("inf", "Infinity")), where
    else:
        assert decoded == expected, f"{where}: {decoded!r} != {expected!r}"


def canonical(value) -> str:
    return json.dumps(value, sort_keys=True)


def bag_schemas(bag_dir: Path) -> dict[str, tuple[str, str]]:
    """topic -> (schema name, schema text) as the bag's MCAP stores them."""
    from mcap.reader import make_reader

    (path,) = sorted(bag_dir.glob("*.mcap"))
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    return {channel.topic: (summary.schemas[channel.schema_id].name, summary.schemas[channel.schema_id].data.decode())
            for channel in summary.channels.values()}


def test_a_viewer_receives_every_message_of_a_lockstep_run_as_the_bag_holds_it(ros_env, processes, viewer_js,
                                                                               tmp_path):
    live, url = start_live(processes, ros_env, "--use-sim-time")
    viewer = start_viewer(processes, viewer_js, url, ros_env)
    viewer.wait_until(lambda: viewer.of("serverInfo"), "serverInfo")
    info = viewer.of("serverInfo")[0]
    assert info["name"] == "uavtrack" and "time" in info["capabilities"]

    out = tmp_path / "run"
    # the run starts once the live server has subscribed to every topic: a 30-step run is over in a
    # second, and on a loaded machine the server once discovered none of the base's topics in that time
    result = subprocess.run([sys.executable, str(RUN_SYSTEM), "--domain-id", ros_env["ROS_DOMAIN_ID"], "--out",
                             str(out), "--steps", str(STEPS), "--uavs", str(UAVS), "--quiet", "--no-plots",
                             "--wait-for-node", live_node_name(live.popen.pid)],
                            env=ros_env, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    bag = out / "bag"
    counts = json.loads((out / "summary.json").read_text())["bag_message_counts"]
    graph_topics = topics.all_topics(UAVS)
    assert set(graph_topics) <= set(counts)

    # every message of the run's topics arrives; the nodes exit, so every one is unadvertised at the end
    viewer.wait_until(lambda: all(len(viewer.messages(t)) >= counts[t] for t in graph_topics),
                      lambda: f"every message of the run (received {Counter(e['topic'] for e in viewer.of('message'))}, "
                              f"the bag holds {counts}; resubscribed: {viewer.of('resubscribe')}; "
                              f"live server: {live.output[-3000:]})")
    viewer.wait_until(lambda: {e["topic"] for e in viewer.of("unadvertise")} >= set(graph_topics),
                      "an unadvertise for every topic of the run")

    # an advertise for every topic of the graph: cdr, ros2msg, the bag's own schema text
    schemas = bag_schemas(bag)
    advertised = {e["channel"]["topic"]: e["channel"] for e in viewer.of("advertise")}
    for topic, type_name in graph_topics.items():
        channel = advertised[topic]
        assert channel["encoding"] == "cdr" and channel["schemaEncoding"] == "ros2msg", channel
        assert channel["schemaName"] == type_name == schemas[topic][0]
        assert channel["schema"] == schemas[topic][1] == schema_text(type_name)
    for topic in set(counts) - set(graph_topics):    # /rosout, /parameter_events: advertised too
        assert topic in advertised, f"{topic} of the bag was never advertised"
    assert not viewer.of("schemaError")

    # decoded by @foxglove/rosmsg2-serialization to the field values the bag holds, message for message
    received = defaultdict(list)
    for event in viewer.of("message"):
        assert "error" not in event, event
        received[event["topic"]].append(event)
    expected = defaultdict(list)
    for message in iter_messages(bag, topics=list(graph_topics)):
        expected[message.topic].append(plain(message.message))
    for topic in graph_topics:
        assert len(received[topic]) == len(expected[topic]) == counts[topic], topic
        # one publisher per topic but /visualization (sim and base) and /diagnostics (base and UAVs):
        # compared in order after sorting, as the interleaving of two writers is the reader's
        decoded = sorted((e["data"] for e in received[topic]), key=canonical)
        bagged = sorted(expected[topic], key=canonical)
        for i, (d, e) in enumerate(zip(decoded, bagged)):
            assert_same(d, e, f"{topic}#{i}")
    # log times and the server's time are the run's simulated time (/clock)
    clock_times = [int(e["time"]) for e in viewer.of("time")]
    assert clock_times == sorted(clock_times) and clock_times[-1] == STEPS * 1_000_000_000
    assert [int(e["logTime"]) for e in received[topics.CLOCK]] == [k * 1_000_000_000 for k in range(STEPS + 1)]


def test_late_viewers_get_the_latched_samples_and_topics_come_and_go(ros_env, processes, viewer_js):
    live, url = start_live(processes, ros_env)
    live_latest, url_latest = start_live(processes, ros_env, "--latched-depth", "1")
    publisher = processes(publisher_args("--latched", 5, "--name", "latcher"), ros_env)
    publisher.wait_for("ready", timeout=DEADLINE_S)
    for server in (live, live_latest):
        server.wait_for("advertised '/latched'", timeout=DEADLINE_S)

    # connecting after the samples were published: the transient-local history at once, in order
    viewer = start_viewer(processes, viewer_js, url, ros_env)
    viewer.wait_until(lambda: len(viewer.messages("/latched")) >= 5, "the 5 latched samples")
    assert [m["data"]["data"] for m in viewer.messages("/latched")] == [f"latched {i}" for i in range(5)]
    latest = start_viewer(processes, viewer_js, url_latest, ros_env)
    latest.wait_until(lambda: latest.messages("/latched"), "the latest latched sample")
    assert [m["data"]["data"] for m in latest.messages("/latched")] == ["latched 4"]
    # a second late viewer gets them too, and the first one gets none twice
    second = start_viewer(processes, viewer_js, url, ros_env)
    second.wait_until(lambda: len(second.messages("/latched")) >= 5, "the latched samples, for a second viewer")
    assert len(viewer.messages("/latched")) == 5

    # the publisher goes: the topic is unadvertised; it comes back: advertised again, with its samples
    assert publisher.interrupt() == 0
    viewer.wait_until(lambda: any(e["topic"] == "/latched" for e in viewer.of("unadvertise")), "unadvertise")
    again = processes(publisher_args("--latched", 2, "--name", "latcher2"), ros_env)
    again.wait_for("ready", timeout=DEADLINE_S)
    viewer.wait_until(lambda: sum(e["channel"]["topic"] == "/latched" for e in viewer.of("advertise")) == 2,
                      "a second advertise of /latched")
    viewer.wait_until(lambda: len(viewer.messages("/latched")) >= 7, "the new publisher's samples")
    assert [m["data"]["data"] for m in viewer.messages("/latched")][5:] == ["latched 0", "latched 1"]
    assert live.interrupt() == 0


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_run_system_live_serves_the_run_and_refuses_a_taken_port(ros_env, processes, viewer_js, tmp_path):
    def run_with_viewer(out, *options):
        port = free_port()
        viewer = start_viewer(processes, viewer_js, f"ws://127.0.0.1:{port}", ros_env, retry_s=DEADLINE_S)
        result = subprocess.run([sys.executable, str(RUN_SYSTEM), "--domain-id", ros_env["ROS_DOMAIN_ID"], "--out",
                                 str(out), "--steps", "20", "--live", str(port), "--quiet", "--no-plots", *options],
                                env=ros_env, capture_output=True, text=True, timeout=180)
        assert result.returncode == 0, result.stdout + result.stderr
        assert f"ws://localhost:{port}" in result.stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["live"]["url"] == f"ws://localhost:{port}"
        viewer.wait_until(lambda: {e["channel"]["topic"] for e in viewer.of("advertise")} >= set(topics.all_topics(2)),
                          "an advertise for every topic of the run")
        return summary, viewer

    # recorded: served from the orchestrator's own (the recorder's) subscriptions, every message of the bag
    summary, viewer = run_with_viewer(tmp_path / "recorded")
    assert summary["live"]["process"] == "orchestrator"
    graph_topics = topics.all_topics(2)
    counts = summary["bag_message_counts"]
    assert {t: summary["live"]["forwarded"][t] for t in graph_topics} == {t: counts[t] for t in graph_topics}
    viewer.wait_until(lambda: all(len(viewer.messages(t)) == counts[t] for t in graph_topics),
                      "every message the bag holds")
    assert int(viewer.of("time")[-1]["time"]) == 20 * 1_000_000_000       # /clock drives the server's time
    # not recorded: uavtrack live as a process of its own
    summary, _ = run_with_viewer(tmp_path / "unrecorded", "--no-record")
    assert summary["live"]["process"] == "own" and summary["live"]["exit_code"] == 0
    assert "advertised '/target/estimate'" in (tmp_path / "unrecorded" / "logs" / "live.log").read_text()

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = taken.getsockname()[1]
        refused = subprocess.run([sys.executable, str(RUN_SYSTEM), "--out", str(tmp_path / "no"), "--live", str(busy)],
                                 env=ros_env, capture_output=True, text=True, timeout=60)
        assert refused.returncode == 2 and f"port {busy}" in refused.stderr, refused.stderr
        assert not (tmp_path / "no").exists()
        alone = subprocess.run(UAVTRACK + ["live", "--port", str(busy)], env=ros_env, capture_output=True,
                               text=True, timeout=60)
        assert alone.returncode == 1 and "cannot serve" in alone.stderr, alone.stderr


def test_the_foxglove_layout_shows_the_graph_topics():
    """The bringup's foxglove_layout.json: the 3D panel in the map frame with /visualization, the plots fed by its
    script from topics of the graph and the base's filter status, the diagnostics panel on /diagnostics."""
    from uavtrack_msgs_py import diagnostics

    layout = json.loads(foxglove_layout().read_text())
    panels = layout["configById"]
    three_d = panels["3D!uavtrack"]
    assert three_d["followTf"] == topics.MAP_FRAME and three_d["topics"][topics.VISUALIZATION]["visible"]
    assert panels["DiagnosticSummary!uavtrack"]["topicToRender"] == topics.DIAGNOSTICS
    (script,) = layout["userNodes"].values()
    source = script["sourceCode"]
    inputs = json.loads(re.search(r"export const inputs = (\[.*?\]);", source).group(1))
    assert set(inputs) == {topics.TARGET_TRUTH, topics.TARGET_ESTIMATE, topics.DIAGNOSTICS}
    output = re.search(r'export const output = "(.*?)";', source).group(1)
    assert f'"{diagnostics.FILTER_STATUS}"' in source
    for key in ("step", "nis", "nis_dof", "trace_p", "state_covariance"):
        assert f'values.get("{key}")' in source
    fields = set(re.findall(r"^  (\w+): number;", source, re.M))
    plotted = [path["value"] for name, panel in panels.items() if name.startswith("Plot!") and name != "Plot!team"
               for path in panel["paths"]]
    assert plotted and all(p.startswith(output + ".") and p.split(".")[-1] in fields for p in plotted), plotted
    # a decentralized team's panel: the truth and each UAV's own estimate, topics of the team's graph
    team = topics.team_topics(4)
    team_paths = [path["value"] for path in panels["Plot!team"]["paths"]]
    assert {p.split(".")[0] for p in team_paths} == {topics.TARGET_TRUTH} | {f"/uav{i}/estimate" for i in range(1, 5)}
    assert all(p.split(".")[0] in team and p.endswith(".pose.pose.position.x") for p in team_paths)
    assert all(three_d["topics"][f"/uav{i}/estimate"]["visible"] for i in range(1, 5))

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])
    assert sorted(leaves(layout["layout"])) == sorted(panels)
