"""The text of ``uavtrack bag info``, laid out like ``ros2 bag info``; a bag whose recorder died before it
closed the bag (``NeverClosed``) is named as such, with what can be read of it and how to recover it."""

from __future__ import annotations

import time
from pathlib import Path

from uavtrack_tools.bag.mcap_summary import read_file_summary, read_metadata
from uavtrack_tools.bag.metadata import METADATA_FILE, NotABag, split_order, storage_files, unfinished_files


class NeverClosed(NotABag):
    """A bag directory with an MCAP file its recorder never finished: metadata.yaml, if any, does not
    describe what the files hold."""


def never_closed_text(bag_dir: Path, unfinished: list[Path]) -> str:
    """What ``bag info`` says of a bag that was never closed: files, size, the messages that can be read (those
    ``reindex`` keeps), the command that recovers it."""
    files = split_order(bag_dir.glob("*.mcap"))
    metadata = "its metadata.yaml does not count them" if (bag_dir / METADATA_FILE).exists() else \
        f"it has no {METADATA_FILE}"
    counts = readable_counts(files, unfinished)
    indent = chr(10) + " " * 19
    return (f"bag '{bag_dir}' was never closed (its recorder died, or is still recording): {', '.join(p.name for p in unfinished)} "
            f"{'has' if len(unfinished) == 1 else 'have'} no summary or footer and {metadata}\n"
            f"{'Files:':<19}{indent.join(p.name for p in files)}\n"
            f"{'Bag size:':<19}{format_size(sum(p.stat().st_size for p in files))}\n"
            f"{'Messages:':<19}{sum(counts.values())} readable (in complete records: what reindex keeps)\n"
            f"{'Topic information:':<19}{indent.join(f'Topic: {name} | Count: {n}' for name, n in counts.items())}\n"
            f"recover it with:   uavtrack bag reindex {bag_dir}")


def readable_counts(files: list[Path], unfinished: list[Path]) -> dict[str, int]:
    """Per topic, the messages of ``files`` a reader gets back: a finished file's from its summary, an
    unfinished (or unreadable) one's from its complete records (``reindex.readable_messages``)."""
    from uavtrack_tools.bag.reindex import readable_messages

    counts: dict[str, int] = {}
    for path in files:
        try:
            found = None if path in unfinished else {t.name: t.message_count for t in read_file_summary(path).topics}
        except Exception:          # not a finished MCAP after all: what it holds is read record by record
            found = None
        if found is None:
            try:
                found = readable_messages(path).counts
            except OSError:
                found = {}
        for name, n in found.items():
            counts[name] = counts.get(name, 0) + n
    return counts


def format_size(size: int) -> str:
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} TiB"


def format_time(nanoseconds: int) -> str:
    seconds, fraction = divmod(int(nanoseconds), 1_000_000_000)
    wall = time.strftime("%b %e %Y %H:%M:%S", time.localtime(seconds))
    return f"{wall}.{fraction:09d} ({seconds}.{fraction:09d})"


def bag_info_text(bag_dir) -> str:
    """``ros2 bag info``'s text; NeverClosed (with ``never_closed_text``) for a bag its recorder never closed."""
    if Path(bag_dir).is_dir() and (unfinished := unfinished_files(Path(bag_dir))):
        raise NeverClosed(never_closed_text(Path(bag_dir), unfinished))
    info = read_metadata(Path(bag_dir))
    files = storage_files(bag_dir)
    start = int(info["starting_time"]["nanoseconds_since_epoch"])
    duration = int(info["duration"]["nanoseconds"])
    indent = "\n" + " " * 19

    def label(name: str) -> str:
        return f"{name + ':':<19}"

    lines = [
        f"{label('Files')}{indent.join(p.name for p in files) or '(none)'}",
        f"{label('Bag size')}{format_size(sum(p.stat().st_size for p in files))}",
        f"{label('Storage id')}{info.get('storage_identifier', '')}",
        f"{label('ROS Distro')}{info.get('ros_distro', '')}",
        f"{label('Duration')}{duration / 1e9:.9f}s",
        f"{label('Start')}{format_time(start)}",
        f"{label('End')}{format_time(start + duration)}",
        f"{label('Messages')}{info.get('message_count', 0)}",
    ]
    topics = info.get("topics_with_message_count") or []
    entries = [
        f"Topic: {t['topic_metadata']['name']} | Type: {t['topic_metadata']['type']} | "
        f"Count: {t['message_count']} | Serialization Format: {t['topic_metadata']['serialization_format']}"
        for t in topics
    ]
    lines.append(f"{label('Topic information')}{indent.join(entries)}")
    return "\n".join(lines)
