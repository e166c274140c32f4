"""``uavtrack bag record|play|info|reindex|convert|analyze``, as ``ros2 bag`` (code: the ``bag`` library;
``analyze``: ``run.analyze``). A new verb is one more ``_add_...`` in ``register``."""

from __future__ import annotations

import dataclasses
import sys
import time

from uavtrack_tools.argtypes import nonnegative_float, nonnegative_int, positive_float
from uavtrack_tools.bag.metadata import NotABag
from uavtrack_tools.bag.storage import StorageError, add_storage_arguments, storage_from_arguments
from uavtrack_tools.cli.common import add_verbs

GROUP = "bag"
HELP = "bags: record, play, info, reindex, convert, analyze"


def register(group, common) -> None:
    subparsers = add_verbs(group)
    for add in (_add_record, _add_play, _add_info, _add_reindex, _add_convert, _add_analyze):
        add(subparsers, common)


def _add_record(subparsers, common) -> None:
    record = subparsers.add_parser(
        "record", parents=[common], help="record topics into a rosbag2 MCAP bag",
        description="Record topics into a rosbag2-layout bag directory of MCAP files, like 'ros2 bag record'. "
                    "SIGINT or SIGTERM finalises the bag.")
    record.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record")
    record.add_argument("-a", "--all", action="store_true", help="record every topic, including ones that appear later")
    record.add_argument("-o", "--output", help="bag directory to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS)")
    record.add_argument("-e", "--exclude", metavar="REGEX", help="with -a: skip topics matching this regex")
    record.add_argument("--include-hidden-topics", action="store_true", help="with -a: record hidden topics too")
    record.add_argument("--use-sim-time", action="store_true", help="log times from /clock instead of the wall clock")
    add_storage_arguments(record)
    record.add_argument("--compression", choices=["zstd", "lz4", "none"], default=None,
                        help="MCAP chunk compression, over the preset's and the config file's (default: zstd)")
    record.add_argument("--flush-period", type=positive_float, default=0.5, metavar="S",
                        help="close the current chunk at least this often (bounds the loss on SIGKILL)")
    record.add_argument("--max-duration", type=float, metavar="S", help="stop by itself after S seconds")
    record.add_argument("--custom-data", action="append", metavar="KEY=VALUE", default=[],
                        help="store this string in the bag (metadata.yaml custom_data and MCAP metadata); repeatable")
    record.set_defaults(handler=_record, command_parser=record)


def _add_play(subparsers, common) -> None:
    play = subparsers.add_parser(
        "play", parents=[common], help="publish a bag's messages onto the graph",
        description="Publish a bag's serialized messages (as recorded, not re-encoded) with the QoS their "
                    "publishers offered and the recorded spacing, like 'ros2 bag play'. SIGINT stops it.")
    play.add_argument("bag", metavar="BAG", help="bag directory, or a lone MCAP file")
    play.add_argument("-r", "--rate", type=positive_float, default=1.0, metavar="R",
                      help="playback speed factor (default 1: the recorded spacing)")
    play.add_argument("--topics", nargs="+", metavar="TOPIC", help="play only these topics (default: all)")
    play.add_argument("--clock", type=positive_float, nargs="?", const=40.0, default=0.0, metavar="HZ",
                      help="publish /clock from the bag's time at HZ (default 40 when given without a value); "
                           "the bag's own /clock is then not played")
    play.add_argument("--start-offset", type=nonnegative_float, default=0.0, metavar="S",
                      help="start S seconds (of bag time) after the bag's start")
    play.add_argument("-l", "--loop", action="store_true", help="start again at the end, until SIGINT")
    play.add_argument("-d", "--delay", type=nonnegative_float, default=0.0, metavar="S",
                      help="wait S seconds before playing (each loop)")
    play.add_argument("-w", "--wait-for-subscribers", type=nonnegative_int, default=0, metavar="N",
                      help="start only once every topic with messages has N matched subscriptions (uavtrack's)")
    play.add_argument("--wait-for-all-acked", type=nonnegative_float, default=5000.0, metavar="MS",
                      help="at the end, wait at most MS milliseconds for reliable subscribers to acknowledge "
                           "every message (default 5000; 0: exit at once)")
    play.set_defaults(handler=_play)


def _add_info(subparsers, common) -> None:
    info = subparsers.add_parser("info", parents=[common], help="summarise a bag",
                                 description="Print a bag's files, size, duration, time range and topics: from "
                                             "metadata.yaml, or from a lone MCAP file's summary.")
    info.add_argument("bag", metavar="BAG", help="bag directory, or a lone MCAP file")
    info.set_defaults(handler=_info)


def _add_reindex(subparsers, common) -> None:
    reindex = subparsers.add_parser(
        "reindex", parents=[common], help="rebuild metadata.yaml (and cut-off MCAP files) of a bag",
        description="Rebuild metadata.yaml from the bag directory's MCAP files, in split order. A file cut off by "
                    "a crash is rewritten with every complete chunk it holds (the original is kept as "
                    "<file>.truncated); a file that cannot be read is left out and named.")
    reindex.add_argument("bag", metavar="DIR", help="bag directory")
    reindex.set_defaults(handler=_reindex)


def _add_convert(subparsers, common) -> None:
    convert = subparsers.add_parser(
        "convert", parents=[common], help="merge, filter, split or recompress bags into new ones",
        description="Write new bags from one or more input bags, like 'ros2 bag convert': the output options file "
                    "has the key output_bags, a list of output bags, each with uri and optionally topics, "
                    "exclude_topics, start_time_ns, end_time_ns, max_bagfile_size, max_bagfile_duration, "
                    "storage_preset_profile, storage_config_uri (docs/recording.md).")
    convert.add_argument("-i", "--input", action="append", nargs="+", required=True, metavar=("URI", "STORAGE_ID"),
                         help="an input bag (directory or lone MCAP file) and optionally its storage id (mcap); "
                              "repeatable")
    convert.add_argument("-o", "--output-options", required=True, metavar="OUTPUT_OPTIONS.yaml",
                         help="YAML file with the output bags (top-level key output_bags)")
    convert.set_defaults(handler=_convert, command_parser=convert)


def _add_analyze(subparsers, common) -> None:
    analyze = subparsers.add_parser(
        "analyze", parents=[common], help="rebuild a run_system run's figures and plots from its bag",
        description="Read a bag recorded by scripts/run_system.py, rebuild the run from its messages and the "
                    "scenario stored in the bag, print its figures (those of summary.json) and write the plots.")
    analyze.add_argument("bag", metavar="BAG", help="bag directory (e.g. runs/<run>/bag), or a lone MCAP file")
    analyze.add_argument("--out", metavar="DIR2", help="directory for the plots (default: DIR_analysis beside DIR)")
    analyze.add_argument("--no-plots", action="store_true", help="do not write the plots")
    analyze.add_argument("--json", metavar="FILE", help="also write the figures as JSON (atomically)")
    analyze.set_defaults(handler=_analyze)


def _record(args, parser) -> int:
    parser = getattr(args, "command_parser", parser)
    from uavtrack_tools.bag.recorder import BagRecorder
    from uavtrack_tools.bag.writer import BagExists
    from uavtrack_tools.ros.session import RosSession

    if args.all == bool(args.topics):
        parser.error("give either -a/--all or one or more topics")
    if args.exclude and not args.all:
        parser.error("--exclude applies to -a/--all only")
    custom_data = {}
    for item in args.custom_data:
        key, sep, value = item.partition("=")
        if not sep or not key:
            parser.error(f"--custom-data takes KEY=VALUE pairs, not {item!r}")
        custom_data[key] = value
    try:
        storage = storage_from_arguments(args)
    except StorageError as error:
        print(f"uavtrack bag record: {error}", file=sys.stderr, flush=True)
        return 2
    if args.compression is not None:
        storage = dataclasses.replace(storage, writer=dataclasses.replace(storage.writer, compression=args.compression))
    output = args.output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")

    def announce(topic, type_name, qos):
        print(f"Subscribed to topic '{topic}' ({type_name}, {qos.reliability.name.lower()}, "
              f"{qos.durability.name.lower()})", flush=True)

    with RosSession("bag_recorder", use_sim_time=args.use_sim_time) as session:
        recorder = BagRecorder(session.node, output, topics=None if args.all else args.topics,
                               exclude=args.exclude, include_hidden=args.include_hidden_topics,
                               flush_period=args.flush_period, storage=storage,
                               on_subscribed=announce, custom_data=custom_data or None)
        try:
            recorder.start()
        except (BagExists, ValueError) as error:
            print(f"uavtrack bag record: {error}", file=sys.stderr, flush=True)
            return 1
        print(f"Recording to '{output}'...", flush=True)
        try:
            _poll_recorder(session, recorder, float("inf") if args.max_duration is None else args.max_duration)
        finally:
            summary = recorder.stop()
    print(f"Recorded {summary.message_count} messages on {len(summary.topics)} topics to '{output}'"
          + (f" ({len(summary.files)} files)" if len(summary.files) > 1 else ""), flush=True)
    return 0


#: how long ``bag record`` waits after a poll that found no message
IDLE_POLL_PERIOD_S = 0.05


def _poll_recorder(session, recorder, seconds: float) -> None:
    """Record for ``seconds`` or until a stop is requested: every poll takes and writes each queued message
    (the clock's too, with sim time); the executor runs only the timers and services (``ros.polling``), once
    per discovery period: its one timer fires no oftener, and a round cost 390 us of CPU here. A poll that
    found nothing waits ``IDLE_POLL_PERIOD_S`` for the next (a keep_last(1000) best-effort topic loses only
    past 20,000 messages/s arriving after a lull), one that took messages ``POLL_PERIOD_S``."""
    from uavtrack_tools.ros.polling import (
        EXECUTOR_PERIOD_S,
        POLL_PERIOD_S,
        handle_ready,
        polling_executor,
        take_messages,
    )

    executor = polling_executor(session.node.context)
    executor.add_node(session.node)
    deadline, executor_due = time.monotonic() + seconds, 0.0
    try:
        while not session.stopping and time.monotonic() < deadline:
            taken = take_messages(session.node.subscriptions)
            recorder.write_pending()
            if time.monotonic() >= executor_due:
                executor_due = time.monotonic() + max(EXECUTOR_PERIOD_S, recorder.discovery_period)
                handle_ready(executor, budget_s=0.01)
            period = POLL_PERIOD_S if taken else IDLE_POLL_PERIOD_S
            time.sleep(min(period, max(0.0, deadline - time.monotonic())))
    finally:
        executor.shutdown(timeout_sec=1.0)


def _play(args, parser) -> int:
    from uavtrack_tools.bag.player import BagPlayer, PlayOptions
    from uavtrack_tools.bag.playlist import load_playlist
    from uavtrack_tools.ros.session import RosSession

    exclude = ("/clock",) if args.clock else ()
    try:
        playlist = load_playlist(args.bag, args.topics, exclude=exclude)
    except NotABag as error:
        print(f"uavtrack bag play: {error}", file=sys.stderr)
        return 2
    if "/clock" in playlist.skipped:
        print("[INFO] [uavtrack bag play]: not playing the bag's /clock: --clock publishes it", file=sys.stderr)
    options = PlayOptions(rate=args.rate, clock_hz=args.clock, start_offset_s=args.start_offset, loop=args.loop,
                          delay_s=args.delay, wait_for_subscribers=args.wait_for_subscribers,
                          wait_for_acked_s=args.wait_for_all_acked / 1000.0)
    with RosSession("bag_play") as session:
        player = BagPlayer(session, playlist, options)
        print(f"Playing '{args.bag}': {playlist.message_count} messages on {len(playlist.topics)} topics, "
              f"{max(0.0, playlist.duration_ns / 1e9 - args.start_offset):.3f} s of bag time at rate {args.rate:g}",
              flush=True)
        result = player.play()
    if result.interrupted:
        print(f"Interrupted after {result.published} messages", flush=True)
        return 0
    print(f"Played {result.published} messages" + (f" ({result.loops} loops)" if args.loop else ""), flush=True)
    if result.unacknowledged:
        print(f"uavtrack bag play: not every subscriber acknowledged the messages of "
              f"{', '.join(result.unacknowledged)} within {args.wait_for_all_acked:g} ms", file=sys.stderr)
    return 0


def _info(args, parser) -> int:
    from uavtrack_tools.bag.info import NeverClosed, bag_info_text

    try:
        print(bag_info_text(args.bag))
    except NeverClosed as error:       # exit 1, as ros2 bag info on a bag without valid metadata
        print(f"uavtrack bag info: {error}", file=sys.stderr)
        return 1
    except NotABag as error:
        print(f"uavtrack bag info: {error}", file=sys.stderr)
        return 2
    return 0


def _reindex(args, parser) -> int:
    from uavtrack_tools.bag.reindex import reindex_bag

    try:
        result = reindex_bag(args.bag)
    except NotABag as error:
        print(f"uavtrack bag reindex: {error}", file=sys.stderr)
        return 2
    for report in result.files:
        if report.rebuilt:
            print(report.describe())
    summary = result.summary
    print(f"Wrote metadata.yaml: {summary.message_count} messages on {len(summary.topics)} topics in "
          f"{len(summary.files)} file{'s' if len(summary.files) != 1 else ''}")
    for report in result.left_out:
        print(f"uavtrack bag reindex: {report.describe()}", file=sys.stderr)
    return 2 if result.left_out else 0


def _convert(args, parser) -> int:
    parser = getattr(args, "command_parser", parser)
    from uavtrack_tools.bag.convert import convert_bags
    from uavtrack_tools.bag.convert_options import ConvertError, load_output_options

    inputs = []
    for given in args.input:
        if len(given) > 2:
            parser.error(f"--input takes a URI and at most a storage id, not {len(given)} values: {given}")
        if len(given) == 2 and given[1] not in ("mcap", ""):
            parser.error(f"--input {given[0]}: storage id {given[1]!r} is not supported (uavtrack reads mcap)")
        inputs.append(given[0])
    try:
        outputs = load_output_options(args.output_options)
        summaries = convert_bags(inputs, outputs)
    except (NotABag, ConvertError) as error:
        print(f"uavtrack bag convert: {error}", file=sys.stderr)
        return 2
    for output, summary in zip(outputs, summaries):
        print(f"Wrote '{output.uri}': {summary.message_count} messages on {len(summary.topics)} topics in "
              f"{len(summary.files)} file{'s' if len(summary.files) != 1 else ''}")
    return 0


def _analyze(args, parser) -> int:
    from pathlib import Path

    from uavtrack_core.files import write_json_atomic
    from uavtrack_tools.run.analyze import analysis_text, analyze_bag

    bag = Path(args.bag)
    plots_dir = None if args.no_plots else Path(args.out) if args.out else bag.parent / f"{bag.resolve().name}_analysis"
    try:
        analysis = analyze_bag(bag, plots_dir)
    except NotABag as error:
        print(f"uavtrack bag analyze: {error}", file=sys.stderr)
        return 2
    print(analysis_text(analysis))
    if args.json:
        print(f"  wrote {write_json_atomic(args.json, analysis.document())}")
    return 0
