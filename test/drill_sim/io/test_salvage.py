"""Damaged bags: a zeroed region in the middle of a split, a recorder killed mid-split.
The damage is found before rosbags reads zeros as an empty chunk, the rest is read
record by record, and ``recover_bag`` writes a clean, indexed copy that rosbags'
AnyReader and the mcap library open, saying what it skipped."""

from __future__ import annotations

import warnings

import pytest

from drill_sim.io.bags import BagRecoveryWarning, BagWriter, joint_state, open_bag, typestore
from drill_sim.io.mcap_salvage import check, salvage
from drill_sim.io.recover import recover_bag

N = 20_000


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run"
    store = typestore()
    with BagWriter(path, store=store) as bag:
        bag.add_topic("/joint_states")
        for k in range(N):
            bag.write_msg("/joint_states", k * 1_000_000,
                          joint_state(store, k * 1e-3, ["upper_disc", "lower_disc"],
                                      [k * 0.01, k * 0.02]))
    return path


def _copy(src, dst):
    dst.mkdir()
    for f in src.iterdir():
        (dst / f.name).write_bytes(f.read_bytes())
    return dst


def _readers(path) -> tuple[int, int]:
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        n_any = reader.message_count
    n_mcap = 0
    for f in sorted(path.glob("*.mcap")):
        with f.open("rb") as fh:
            n_mcap += sum(1 for _ in make_reader(fh).iter_messages())
    return n_any, n_mcap


def test_a_clean_split_checks_out(clean):
    (split,) = clean.glob("*.mcap")
    assert check(split) == []
    assert len(salvage(split).messages) == N


@pytest.mark.parametrize("where", [0.5, 0.25, 0.8])
def test_4_kib_zeroed_in_the_middle_are_skipped_and_the_rest_recovered(clean, tmp_path,
                                                                       where):
    bad = _copy(clean, tmp_path / "bad")
    (split,) = bad.glob("*.mcap")
    data = bytearray(split.read_bytes())
    m = int(len(data) * where)
    data[m:m + 4096] = bytes(4096)
    split.write_bytes(bytes(data))
    assert check(split)                              # found, not read as empty
    with pytest.warns(BagRecoveryWarning, match="damaged"):
        bag = open_bag(bad)
    got = [t for _, _, t, _ in bag.messages()]
    # a 4 KiB hole holds some 36 messages of ~115 bytes; a damaged chunk header
    # loses no more than that when the chunk is stored uncompressed
    assert N - 200 <= len(got) < N and got == sorted(got)
    r = recover_bag(bad, tmp_path / "fixed")
    assert r.n_messages == len(got) and any("skipped" in n for n in r.notes)
    assert _readers(r.output) == (len(got), len(got))
    assert check(next(r.output.glob("*.mcap"))) == []


def test_a_split_cut_off_by_a_kill_is_recovered_to_its_last_whole_chunk(clean, tmp_path):
    bad = _copy(clean, tmp_path / "cut")
    (split,) = bad.glob("*.mcap")
    data = split.read_bytes()
    split.write_bytes(data[: int(len(data) * 0.6)])  # no summary, no footer
    (bad / "metadata.yaml").unlink()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagRecoveryWarning)
        n = sum(1 for _ in open_bag(bad).messages())
    assert 0.5 * N < n < 0.65 * N          # the cut chunk is lost, the ones before kept
    r = recover_bag(bad, tmp_path / "fixed")
    assert r.n_messages == n and _readers(r.output) == (n, n)
    assert (r.output / "metadata.yaml").is_file()
