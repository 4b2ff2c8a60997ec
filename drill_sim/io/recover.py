"""Rebuild a damaged or unclosed bag as a clean one (what ``drill-rig bag recover`` does).

Like ``ros2 bag reindex``, but it never touches the original: every message that
:func:`drill_sim.io.bags.open_bag` can read (the indexed splits, and, record by record,
the splits that were not closed or are damaged, skipping damaged regions:
:mod:`drill_sim.io.mcap_salvage`) is written, in log-time order, into a new bag folder
with a summary, an index and ``metadata.yaml`` (:class:`drill_sim.io.bags.BagWriter`),
readable by rosbags' AnyReader and by the indexed mcap reader. The report says what
was read, from which files, and what was skipped.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

from drill_sim.io.bags import BagRecoveryWarning, BagWriter, open_bag


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover_bag` did: source, new folder, messages per topic, and the
    notes of the reading (unindexed, truncated, skipped regions; empty: it was clean)."""

    source: Path
    output: Path
    counts: dict[str, int]
    notes: tuple[str, ...]

    @property
    def n_messages(self) -> int:
        return sum(self.counts.values())


def default_output(source) -> Path:
    """``BAG-recovered`` beside ``BAG``."""
    source = Path(source)
    return source.with_name(source.name.rstrip("/") + "-recovered")


def recover_bag(source, output=None, split_duration: float | None = None) -> Recovery:
    """Read the bag folder ``source`` as far as it is readable and write it anew into
    ``output`` (default :func:`default_output`; must not exist). BagError if nothing in
    ``source`` is readable or ``output`` cannot be made."""
    source = Path(source)
    output = default_output(source) if output is None else Path(output)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagRecoveryWarning)
        bag = open_bag(source)
    writer = BagWriter(output, split_duration=split_duration, store=bag.store)
    try:
        for topic, msgtype in sorted(bag.topics.items()):
            writer.add_topic(topic, msgtype)
        batch = []
        for topic, _, t, data in bag.messages():
            batch.append((topic, t, data))
            if len(batch) >= 10_000:
                writer.write_batch(batch)
                batch = []
        writer.write_batch(batch)
    finally:
        writer.close()
    return Recovery(source, output, dict(writer.counts), tuple(bag.notes))


__all__ = ["Recovery", "default_output", "recover_bag"]
