"""A run rebuilt from its messages: ``RunCollector`` (messages in, the core's ``Run`` out)
and ``RunMonitor`` (the orchestrator's subscriptions that feed it live).

The collector takes the truth, the estimate, the base's diagnostics (full
covariance, NIS, latency), every UAV's odometry, measurement and command, and
fills per-step arrays shaped like ``uavtrack_core.simulation.Run``. The same
collector rebuilds a run from a bag (``feed(topic, message)``), so a bag's
analysis and the live summary compute the same numbers.

Many targets (``Scenario.multi_target``): the truth is ``/targets/truth`` and the base's
``/targets/tracks`` closes a step; the collector keeps both per step (``targets_truth``, ``tracks``) with
the base's plan and update times from /diagnostics (``step_ms``, ``update_ms``), for ``multi_run``.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import QuaternionStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import PointCloud2

from uavtrack_core.simulation import Run
from uavtrack_msgs_py import clouds, conversions, diagnostics, endpoints, qos, topics
from uavtrack_msgs_py.cdr import CdrError

READER_DEPTH = 1000
#: deferred messages read into the arrays once this many are waiting: the run's memory stays flat in its
#: length (holding every message's bytes until the end grew the orchestrator by ~3.3 KB a step at N = 2)
DEFER_LIMIT = 4096


def _reader_qos(writer_qos: QoSProfile) -> QoSProfile:
    """Same reliability and durability as the writers, with a deep queue so a busy monitor loses nothing."""
    return QoSProfile(history=writer_qos.history, depth=READER_DEPTH, reliability=writer_qos.reliability,
                      durability=writer_qos.durability)


class RunCollector:
    """Per-step arrays of one run, filled message by message; ``run()`` returns them as a Run."""

    def __init__(self, scenario, controller: str, seed: int):
        self.scenario = scenario
        self.controller, self.seed = controller, seed
        n, t = scenario.n_uavs, scenario.steps
        self.dt = scenario.dt
        self.truth = np.full((t + 1, 4), np.nan)
        self.estimate = np.full((t + 1, 4), np.nan)
        self.covariance = np.full((t + 1, 4, 4), np.nan)
        self.positions = np.full((t + 1, n, 2), np.nan)
        self.headings = np.full((t + 1, n), np.nan)
        self.commands = np.full((t + 1, n), np.nan)
        self.measurements = np.full((t + 1, 2 * n), np.nan)
        self.nis = np.full(t + 1, np.nan)
        self.plan_ms = np.full(t + 1, np.nan)
        self.latency_ms = np.full(t + 1, np.nan)
        self.closed = np.zeros(t + 1, dtype=bool)     # the base's step-closing message arrived
        self.multi = scenario.multi_target
        self.targets_truth: dict[int, tuple[np.ndarray, np.ndarray]] = {}   # many targets: step -> (ids, states)
        self.tracks: dict[int, clouds.Tracks] = {}
        self.step_ms = np.full(t + 1, np.nan)
        self.update_ms = np.full(t + 1, np.nan)
        self.last_filter_values: dict[str, str] = {}
        self.stale_seen: dict[int, int] = {}      # UAV index -> first step the base marked it stale
        self._deferred: list[tuple[str, bytes]] = []   # (topic, CDR bytes) not yet read
        self.estimates_received = 0
        self.last_estimate_step = -1
        self._contiguous = -1          # steps_completed, kept up to date by on_estimate
        self.handlers = {topics.TARGET_TRUTH: self.on_truth, topics.TARGET_ESTIMATE: self.on_estimate,
                         topics.DIAGNOSTICS: self.on_diagnostics}
        # the deferred topics' bytes, read field by field (``cdr.CdrReader``): rclpy's deserialisation of
        # 900 steps' worth took 1-2 s of the summary after a 2-UAV run
        self.raw_handlers = {topics.TARGET_TRUTH: lambda d: self._store_truth(*conversions.truth_from_cdr(d, self.dt))}
        if self.multi:
            self.raw_handlers[topics.TARGETS_TRUTH] = \
                lambda d: self._store_targets(*clouds.targets_truth_from_cdr(d, self.dt))
            self.raw_handlers[topics.TARGETS_TRACKS] = lambda d: self._store_tracks(clouds.tracks_from_cdr(d, self.dt))
            for name in (topics.TARGETS_TRUTH, topics.TARGETS_TRACKS):
                self.handlers[name] = lambda m, name=name: self.raw_handlers[name](clouds.cloud_bytes(m))
        for i in range(n):
            self.handlers[topics.uav_topic(i, topics.UAV_ODOM)] = lambda m, i=i: self.on_odometry(i, m)
            self.handlers[topics.uav_topic(i, topics.UAV_MEASUREMENT)] = lambda m, i=i: self.on_measurement(i, m)
            self.handlers[topics.uav_topic(i, topics.UAV_CMD_HEADING)] = lambda m, i=i: self.on_command(i, m)
            self.raw_handlers[topics.uav_topic(i, topics.UAV_ODOM)] = \
                lambda d, i=i: self._store_odometry(i, *conversions.uav_state_from_cdr(d, self.dt))
            self.raw_handlers[topics.uav_topic(i, topics.UAV_MEASUREMENT)] = \
                lambda d, i=i: self._store_measurement(i, *conversions.measurement_from_cdr(d, self.dt))
            self.raw_handlers[topics.uav_topic(i, topics.UAV_CMD_HEADING)] = \
                lambda d, i=i: self._store_command(i, *conversions.command_from_cdr(d, self.dt))

    def feed(self, topic: str, message) -> None:
        """Take one message of ``topic`` (messages of other topics are ignored)."""
        handler = self.handlers.get(topic)
        if handler is not None:
            handler(message)

    def defer(self, topic: str, data: bytes) -> None:
        """Take one serialized message of ``topic`` (one of ``raw_handlers``') now and read it only when the
        arrays are read (``sync``): the run's loop needs the estimate and diagnostics live, the rest only
        at the end; read in batches of ``DEFER_LIMIT``)."""
        self._deferred.append((topic, data))
        if len(self._deferred) >= DEFER_LIMIT:
            self.sync()

    def sync(self) -> None:
        """Read every deferred message into the arrays (in arrival order); bytes that are not a message
        are skipped (the base counted them as ``malformed``)."""
        deferred, self._deferred = self._deferred, []
        for topic, data in deferred:
            try:
                self.raw_handlers[topic](data)
            except CdrError:
                pass

    def last_odometry_step(self, i: int) -> int:
        """The newest step of UAV ``i``'s odometry received (-1: none)."""
        self.sync()
        have = np.flatnonzero(np.isfinite(self.headings[:, i]))
        return int(have[-1]) if have.size else -1

    def _valid(self, k: int) -> bool:
        return 0 <= k <= self.scenario.steps

    def on_truth(self, msg):
        self._store_truth(*conversions.truth_from_message(msg, self.dt))

    def _store_truth(self, state, k):
        if self._valid(k):
            self.truth[k] = state

    def on_estimate(self, msg):
        self._store_estimate(*conversions.estimate_from_message(msg, self.dt))

    def on_estimate_data(self, data: bytes):
        """A serialized /target/estimate (it closes its step); malformed bytes are skipped."""
        try:
            self._store_estimate(*conversions.estimate_from_cdr(data, self.dt))
        except CdrError:
            pass

    def _store_estimate(self, state, _blocks, k):
        if self._valid(k):
            self.estimate[k] = state
            self._step_closed(k)

    def on_tracks_data(self, data: bytes):
        """Many targets: a serialized /targets/tracks (it closes its step); malformed bytes are skipped."""
        try:
            self._store_tracks(clouds.tracks_from_cdr(data, self.dt))
        except CdrError:
            pass

    def _store_tracks(self, tracks: clouds.Tracks):
        if self._valid(tracks.step):
            self.tracks[tracks.step] = tracks
            self._step_closed(tracks.step)

    def _store_targets(self, ids, states, k):
        if self._valid(k):
            self.targets_truth[k] = (ids, states)

    def _step_closed(self, k: int):
        self.closed[k] = True
        self.estimates_received += 1
        self.last_estimate_step = max(self.last_estimate_step, k)
        while self._contiguous < self.scenario.steps and self.closed[self._contiguous + 1]:
            self._contiguous += 1

    def on_diagnostics(self, msg):
        self.on_report(diagnostics.report_from_message(msg))

    def on_report(self, report: diagnostics.Report):
        """The base's numbers of one /diagnostics array (a UAV's own arrays hold none)."""
        k = report.step(self.dt)
        values = report.values.get(diagnostics.FILTER_STATUS)
        if values is None or not self._valid(k):
            return
        if self.multi:
            self.step_ms[k] = float(values.get("step_ms", "nan")) if k > 0 else np.nan
            self.update_ms[k] = float(values.get("update_ms", "nan")) if k > 0 else np.nan
        else:
            self.covariance[k] = diagnostics.covariance_from_text(values["state_covariance"])
            self.nis[k] = float(values["nis"]) if k > 0 else np.nan
        self.plan_ms[k] = float(values.get("plan_ms", "nan"))
        self.latency_ms[k] = float(values.get("measurement_to_command_ms", "nan"))
        if k >= int(self.last_filter_values.get("step", -1)):
            self.last_filter_values = values
        for i in range(self.scenario.n_uavs):
            if report.levels.get(diagnostics.link_status_name(i)) == diagnostics.STALE:
                self.stale_seen.setdefault(i, k)

    def on_odometry(self, i, msg):
        self._store_odometry(i, *conversions.uav_state_from_message(msg, self.dt))

    def _store_odometry(self, i, position, heading, k):
        if self._valid(k):
            self.positions[k, i] = position
            self.headings[k, i] = heading

    def on_measurement(self, i, msg):
        self._store_measurement(i, *conversions.measurement_from_message(msg, self.dt))

    def _store_measurement(self, i, tau, doppler, k, _frame):
        if self._valid(k):
            self.measurements[k, i] = tau
            self.measurements[k, self.scenario.n_uavs + i] = doppler

    def on_command(self, i, msg):
        self._store_command(i, *conversions.command_from_message(msg, self.dt))

    def _store_command(self, i, heading, k):
        if self._valid(k):
            self.commands[k, i] = heading

    @property
    def steps_completed(self) -> int:
        """Lockstep: the last step k such that every estimate 0..k has arrived; realtime: the newest
        estimate's step (a step can go without one: the base's outage); -1: none yet."""
        return self._contiguous if self.scenario.mode == "lockstep" else self.last_estimate_step

    def steps_without_estimate(self, steps: int | None = None) -> list[int]:
        """The steps 0..``steps`` (default: the steps completed) with no estimate: a realtime base's outage."""
        t = self.steps_completed if steps is None else steps
        return [int(k) for k in np.flatnonzero(~self.closed[:t + 1])]

    def run(self, steps: int | None = None) -> Run:
        """The run up to ``steps`` (default: the steps completed), as the core's Run."""
        self.sync()
        t = self.steps_completed if steps is None else steps
        sl = slice(0, t + 1)
        return Run(controller=self.controller, seed=self.seed, dt=self.dt,
                   truth=self.truth[sl].copy(), estimate=self.estimate[sl].copy(),
                   covariance=self.covariance[sl].copy(), uav_positions=self.positions[sl].copy(),
                   uav_headings=self.headings[sl].copy(), commands=self.commands[sl].copy(),
                   measurements=self.measurements[sl].copy(), nis=self.nis[sl].copy(),
                   cost=np.full(t + 1, np.nan), shadow_cost=np.full(t + 1, np.nan),
                   step_seconds=self.plan_ms[sl] / 1e3)


class RunMonitor:
    """Feeds a RunCollector as messages arrive: from the ``recorder``'s subscriptions when the run is
    recorded (one subscription per topic in the process, not two), else from its own on ``node``.

    The estimate is the exception: its subscription is the start gate (``open_gate``)."""

    def __init__(self, node: Node, collector: RunCollector, recorder=None):
        self.node = node
        self.collector = collector
        self.recorder = recorder
        self.estimate_subscription = None
        self.absent: set[int] = set()                   # UAV indices lost during start-up: not expected
        self.subscriptions: dict[str, object] = {}      # topic -> own subscription (not recording)
        self._handlers: dict[str, list] = {}
        multi = collector.multi
        types = {topics.truth_topic(multi): PointCloud2 if multi else Odometry}
        team = getattr(collector, "team", False)
        for i in range(collector.scenario.n_uavs if team else 0):    # a team's estimates feed the gate
            types.update({topics.uav_topic(i, topics.UAV_ODOM): Odometry,
                          topics.uav_topic(i, topics.UAV_PEER): PointCloud2,
                          topics.uav_topic(i, topics.UAV_INTENT): PointCloud2})
        for i in range(0 if team else collector.scenario.n_uavs):
            types[topics.uav_topic(i, topics.UAV_ODOM)] = Odometry
            if not multi:        # the echoes are in the bag; the figures need the tracks only
                types[topics.uav_topic(i, topics.UAV_MEASUREMENT)] = Vector3Stamped
            types[topics.uav_topic(i, topics.UAV_CMD_HEADING)] = QuaternionStamped
        self._report_handlers = [collector.on_report]
        for name, msg_type in types.items():
            if recorder is not None:   # decoded when read, not on arrival
                recorder.listen(name, lambda data, name=name: collector.defer(name, data))
            elif team:
                self.consume_raw(name, msg_type, lambda data, name=name: collector.defer(name, data))
            else:
                self.consume(name, msg_type, collector.handlers[name])
        # /diagnostics live, read once per array for every consumer (``consume_reports``)
        if recorder is not None:
            recorder.listen(topics.DIAGNOSTICS, self._on_diagnostics_data)
        else:
            self.consume(topics.DIAGNOSTICS, DiagnosticArray,
                         lambda msg: self._dispatch_report(diagnostics.report_from_message(msg)))

    def consume_reports(self, handler) -> None:
        """Also call ``handler(report)`` with every /diagnostics array (``diagnostics.Report``)."""
        self._report_handlers.append(handler)

    def _on_diagnostics_data(self, data: bytes) -> None:
        try:
            report = diagnostics.report_from_cdr(data)
        except CdrError:               # not a DiagnosticArray (the bag keeps it as it came)
            return
        self._dispatch_report(report)

    def _dispatch_report(self, report) -> None:
        for handler in self._report_handlers:
            handler(report)

    def consume(self, topic: str, msg_type, handler) -> None:
        """Call ``handler(message)`` for every message of ``topic``, from an own subscription (a run not
        recorded)."""
        if topic not in self.subscriptions:
            handlers = self._handlers[topic] = []

            def dispatch(msg):
                for h in handlers:
                    h(msg)

            self.subscriptions[topic] = endpoints.subscription(self.node, msg_type, topic, dispatch,
                                                               _reader_qos(qos.CONTROL))
        self._handlers[topic].append(handler)

    def consume_raw(self, topic: str, msg_type, handler) -> None:
        """Call ``handler(bytes)`` for every serialized message of ``topic``, from an own subscription."""
        self.subscriptions[topic] = endpoints.subscription(self.node, msg_type, topic, handler,
                                                           _reader_qos(qos.CONTROL), raw=True)

    def unmatched(self) -> list[str]:
        """Topics whose subscription here (the recorder's, or this monitor's) has not yet matched
        every expected publisher: until it has, a publisher's first messages could be missed."""
        lacking = []
        for name, count in self.expected_publishers().items():
            if self.recorder is not None:
                matched = self.recorder.matched_publishers(name)
            elif name in self.subscriptions:
                matched = self.subscriptions[name].get_publisher_count()
            else:
                continue
            if matched < count:
                lacking.append(name)
        return lacking

    def expected_publishers(self) -> dict[str, int]:
        """Topic -> publishers the complete graph has (the sim and the base both draw markers); an
        absent UAV's own topics are not expected (its commands are: the base sends them)."""
        sc = self.collector.scenario
        if sc.team.decentralized:     # no base: the sim alone draws markers
            expected = {name: 1 for name in topics.of_scenario(sc)}
            for i in self.absent:
                for relative in (topics.UAV_ODOM, topics.UAV_ESTIMATE, topics.UAV_PEER, topics.UAV_INTENT):
                    expected.pop(topics.uav_topic(i, relative), None)
            return expected
        expected = {name: 1 for name in topics.all_topics(sc.n_uavs, sc.multi_target)}
        expected[topics.VISUALIZATION] = 2
        for i in self.absent:
            for relative in (topics.UAV_ODOM, topics.measurement_topic(sc.multi_target)):
                expected.pop(topics.uav_topic(i, relative), None)
        return expected

    def not_subscribed_by(self, node_name: str) -> list[str]:
        """Expected topics on which node ``node_name`` (another process's: ``uavtrack live``) has no
        subscription yet in this node's view of the graph."""
        return [name for name in self.expected_publishers()
                if not any(info.node_name == node_name for info in self.node.get_subscriptions_info_by_topic(name))]

    def lacking_publishers(self) -> list[str]:
        """Topics still lacking publishers in this node's view of the graph (empty: complete)."""
        return [name for name, count in self.expected_publishers().items()
                if self.node.count_publishers(name) < count]

    def open_gate(self) -> None:
        """Subscribe to the estimate. The base waits for this subscriber (and the recorder's) before
        step 0; open it once ``unmatched()`` is empty, so the run starts only when every publisher
        of the graph has matched this process's subscriptions."""
        if self.estimate_subscription is None and getattr(self.collector, "team", False):
            self.estimate_subscription = [endpoints.subscription(
                self.node, Odometry, topics.uav_topic(i, topics.UAV_ESTIMATE),
                lambda data, i=i: self.collector.on_estimate_data(i, data), _reader_qos(qos.CONTROL), raw=True)
                for i in range(self.collector.scenario.n_uavs)]
        elif self.estimate_subscription is None and self.collector.multi:
            self.estimate_subscription = endpoints.subscription(
                self.node, PointCloud2, topics.TARGETS_TRACKS, self.collector.on_tracks_data, _reader_qos(qos.CONTROL),
                raw=True)
        elif self.estimate_subscription is None:
            self.estimate_subscription = endpoints.subscription(
                self.node, Odometry, topics.TARGET_ESTIMATE, self.collector.on_estimate_data, _reader_qos(qos.CONTROL),
                raw=True)


def multi_run(collector: RunCollector, steps: int, bank_states):
    """The many-targets run of steps 0..``steps`` as the core's ``MultiRun`` (truth, tracks, the base's
    times); ``bank_states``: the known-association bank's per step (the base cannot run it: it does not
    know which echo is whose), from the offline run of the same seed. A step without tracks (a realtime
    outage) has none."""
    from uavtrack_core.multitarget.simulation import MultiRun
    from uavtrack_core.multitarget.tracker import StepTracks

    collector.sync()
    empty = StepTracks(np.zeros(0, dtype=int), np.zeros((0, 4)), np.zeros((0, 4, 4)), np.zeros(0, dtype=bool))
    run = MultiRun(collector.controller, collector.seed, collector.dt)
    for k in range(steps + 1):
        ids, states = collector.targets_truth.get(k, (np.zeros(0, dtype=int), np.zeros((0, 4))))
        t = collector.tracks.get(k)
        run.truth_ids.append(ids)
        run.truth_states.append(states)
        run.tracks.append(empty if t is None else StepTracks(t.ids, t.states, t.covariances, t.confirmed))
        run.bank_states.append(bank_states[k])
        run.step_seconds.append(collector.step_ms[k] / 1e3)
        run.update_seconds.append(collector.update_ms[k] / 1e3)
    return run
