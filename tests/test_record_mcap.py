"""The full-rate MCAP session log: every tick on every topic, JSON messages under jsonschema
schemas, `sherlearn convert` round trip, clear errors for corrupt / truncated / foreign logs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from sherlearn import cli  # noqa: E402
from sherlearn.errors import DatasetError  # noqa: E402
from sherlearn.record import load_dataset, read_conditions  # noqa: E402
from sherlearn.record.convert import convert_log  # noqa: E402
from sherlearn.record.foxglove_msgs import TOPICS as FOX_TOPICS  # noqa: E402
from sherlearn.record.mcap_read import read_session  # noqa: E402
from sherlearn.record.mcap_schemas import schemas  # noqa: E402
from sherlearn.record.session import Controls, RecordConfig, record_session  # noqa: E402
from sherlearn.report.sources import CONDITION_COLUMN  # noqa: E402
from sherlearn.teleop.scripted import ScriptedSurgeon  # noqa: E402

TICK_TOPICS = ("/observation", "/action", "/safety", "/right/sclera_force",
               "/left/sclera_force", "/joint_state")


class RerecordFirst(Controls):
    def __init__(self) -> None:
        super().__init__(keyboard=False)

    def poll(self, attempt: int, tick: int) -> None:
        if attempt == 0 and tick == 14:
            self.events["rerecord_episode"] = self.events["exit_early"] = True


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("mcap")
    root, log = base / "demos", base / "s.mcap"
    res = record_session(RecordConfig(root=root, episodes=2, episode_time_s=0.4, seed=7,
                                      progress=False, log_path=log), ScriptedSurgeon(),
                         controls=RerecordFirst())
    assert res.saved == [0, 1] and res.discarded == 1
    return root, log


def test_every_tick_on_every_topic_with_json_schemas(session: tuple[Path, Path]) -> None:
    from mcap.reader import make_reader

    _, log = session
    with open(log, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        by_topic = {}
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert (schema.encoding, ch.message_encoding) == ("jsonschema", "json")
            assert json.loads(schema.data)["type"] == "object"
            by_topic[ch.topic] = summary.statistics.channel_message_counts.get(ch.id, 0)
        assert set(by_topic) == set(schemas()) | set(FOX_TOPICS)
        ticks = 15 + 40 + 40  # the re-recorded attempt is logged too
        for topic in TICK_TOPICS:
            assert by_topic[topic] == ticks, topic
        assert by_topic["/episode"] == 6 and by_topic["/session"] == 1
        props = {t: schema["properties"] for t, (_name, schema) in schemas().items()}
        assert by_topic["/tf"] == ticks  # the Foxglove topics: tests/test_foxglove_mcap.py
        times = []
        for _schema, ch, msg in reader.iter_messages(topics=list(TICK_TOPICS) + ["/episode"]):
            data = json.loads(msg.data)
            assert set(data) <= set(props[ch.topic]), ch.topic
            if ch.topic == "/right/sclera_force":
                times.append(msg.log_time)
                assert data["norm_mN"] == pytest.approx(np.hypot(data["fx_mN"], data["fy_mN"]))
        assert np.all(np.diff(times) >= 10_000_000 - 1)  # 100 Hz robot clock, monotonic


def test_attempts_read_back(session: tuple[Path, Path]) -> None:
    info, attempts = read_session(session[1])
    assert info.meta["control_rate_hz"] == 100 and info.meta["dataset_fps"] == 100
    got = [(a.status, a.episode_index, len(a.frames), a.condition["seed"]) for a in attempts]
    assert got == [("discarded", None, 15, 7), ("saved", 0, 40, 7), ("saved", 1, 40, 8)]


def test_convert_round_trip_is_exact(session: tuple[Path, Path], tmp_path: Path) -> None:
    root, log = session
    out = tmp_path / "converted"
    assert cli.main(["convert", str(log), "--root", str(out)]) == 0
    a = load_dataset(root).hf_dataset.with_format("numpy")
    b = load_dataset(out).hf_dataset.with_format("numpy")
    assert len(a) == len(b) == 80
    for key in a.column_names:
        if key != CONDITION_COLUMN:  # the episode's condition, said differently: below
            np.testing.assert_array_equal(np.stack(a[key]), np.stack(b[key]), err_msg=key)
    ca, cb = read_conditions(root), read_conditions(out)
    assert {json.loads(t)["source"] for t in b[CONDITION_COLUMN]} == {"sherlearn convert"}
    for i in (0, 1):
        for k in ("mode", "posture", "operator", "seed", "safety", "task"):
            assert ca[i][k] == cb[i][k]
    assert cb[0]["source"] == "sherlearn convert"


def test_convert_lower_fps(session: tuple[Path, Path], tmp_path: Path) -> None:
    res = convert_log(session[1], tmp_path / "c10", fps=10)
    assert res.episodes == [0, 1] and len(res.skipped) == 1
    assert load_dataset(tmp_path / "c10").fps == 10
    assert len(load_dataset(tmp_path / "c10")) == 8


def test_corrupt_truncated_and_foreign_logs(session: tuple[Path, Path], tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(os.urandom(4096))
    rc = cli.main(["convert", str(junk), "--root", str(tmp_path / "o1")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "not a readable MCAP file" in err and "\n" not in err

    data = session[1].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 6 // 10])
    with pytest.raises(DatasetError, match="truncated .* pass --salvage"):
        convert_log(cut, tmp_path / "o2")

    flipped = bytearray(data)
    mid = len(flipped) // 2
    flipped[mid: mid + 64] = os.urandom(64)
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(flipped))
    with pytest.raises(DatasetError):
        convert_log(bad, tmp_path / "o3")

    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with open(other, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("x", "jsonschema", b'{"type":"object"}')
        cid = w.register_channel("/x", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    with pytest.raises(DatasetError, match="not a sherlearn session log"):
        convert_log(other, tmp_path / "o4")
    with pytest.raises(DatasetError, match="no MCAP log"):
        convert_log(tmp_path / "missing.mcap", tmp_path / "o5")


def test_non_finite_values_are_null_and_read_back_as_nan(tmp_path: Path) -> None:
    """A NaN or infinite reading (a fault) is logged as JSON null on every topic and read back
    as NaN; finite float32 values come back exactly."""
    from mcap.reader import make_reader

    from sherlearn.features import FEATURES, fill_copies
    from sherlearn.record.mcap_log import SessionLog

    rng = np.random.default_rng(3)
    frame = {f.key: rng.standard_normal(f.dim).astype(np.float32) for f in FEATURES}
    frame["observation.sclera_force"][1] = np.nan
    # a feature that copies another (a name lerobot reads, the state's sclera force) is rebuilt
    frame = fill_copies(frame)
    frame["observation.state"][0] = np.inf
    frame["safety.applied_joint_velocity"][9] = -np.inf
    path = tmp_path / "nan.mcap"
    with SessionLog(path, 0.01, {"dataset_fps": 100}) as log:
        log.start_attempt("t", {"seed": 0})
        log.log_tick(frame, 0, 0.0)
        log.end_attempt(0)
    with open(path, "rb") as fh:
        msgs = {ch.topic: json.loads(m.data)
                for _, ch, m in make_reader(fh).iter_messages(topics=list(TICK_TOPICS))}
    assert msgs["/right/sclera_force"]["fy_mN"] is None
    assert msgs["/right/sclera_force"]["norm_mN"] is None
    assert msgs["/joint_state"]["position"][0] is None
    assert msgs["/joint_state"]["applied_velocity"][9] is None
    _, attempts = read_session(path)
    (got,) = [a.frames[0] for a in attempts]
    for key, want in frame.items():
        exp = np.where(np.isfinite(want), want, np.nan).astype(np.float32)
        np.testing.assert_array_equal(got[key], exp, err_msg=key)
