"""EpisodeWriter over lerobot's LeRobotDataset: round trip, conditions, resume, crash recovery,
clear errors for missing / corrupt / truncated datasets. Synthetic frames, no simulation."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from sherlearn.errors import DatasetError  # noqa: E402
from sherlearn.features import FEATURES  # noqa: E402
from sherlearn.record import (  # noqa: E402
    EpisodeWriter,
    check_dataset,
    dataset_features,
    load_dataset,
    read_conditions,
    recover,
)

REPO = "sherlearn/test"


def frames(n: int, seed: int = 0) -> list[dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [{f.key: rng.standard_normal(f.dim).astype(np.float32) for f in FEATURES}
            for _ in range(n)]


def write(root: Path, lengths: list[int], resume: bool = False, **kw: object) -> EpisodeWriter:
    w = (EpisodeWriter.resume(root, REPO, **kw) if resume
         else EpisodeWriter.create(root, REPO, **kw))
    start = w.num_episodes
    for i, n in enumerate(lengths):
        for fr in frames(n, seed=start + i):
            w.add_frame(fr, f"task {(start + i) % 2}")
        assert w.save_episode({"seed": start + i, "mode": "bmat"}) == start + i
    w.finalize()
    return w


@pytest.fixture(scope="module")
def three(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("ds") / "three"
    write(root, [30, 20, 25])
    return root


def test_round_trip_loads_with_plain_lerobot(three: Path) -> None:
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(REPO, root=three)
    assert ds.num_episodes == 3 and len(ds) == 75 and ds.fps == 100
    assert ds.meta.robot_type == "sher_pair"
    hf = ds.hf_dataset.with_format("numpy")
    ep = np.asarray(hf["episode_index"])
    assert list(np.unique(ep)) == [0, 1, 2]
    want = frames(20, seed=1)
    got = np.stack(hf["observation.sclera_force"])[ep == 1]
    np.testing.assert_array_equal(got, np.stack([f["observation.sclera_force"] for f in want]))
    assert ds[30]["task"] == "task 1"


def test_conditions_recoverable(three: Path) -> None:
    conds = read_conditions(three)
    assert sorted(conds) == [0, 1, 2]
    assert conds[2] == {"seed": 2, "mode": "bmat"}


def test_load_dataset_dataloader_with_action_chunks(three: Path) -> None:
    import torch

    ds = load_dataset(three, delta_timestamps={"action": [i / 100 for i in range(5)]})
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=16, shuffle=False)))
    assert batch["action"].shape == (16, 5, 12)
    assert batch["action_is_pad"].shape == (16, 5)


def test_resume_is_contiguous_and_discard_drops(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    write(root, [10])
    w = EpisodeWriter.resume(root, REPO)
    assert w.num_episodes == 1
    for fr in frames(7):
        w.add_frame(fr, "dropped")
    assert w.discard_episode() == 7
    for fr in frames(12, seed=5):
        w.add_frame(fr, "kept")
    assert w.save_episode({"seed": 5}) == 1
    w.finalize()
    ds = load_dataset(root)
    assert ds.num_episodes == 2 and len(ds) == 22
    assert sorted(set(np.asarray(ds.hf_dataset.with_format("numpy")["episode_index"]))) == [0, 1]
    assert read_conditions(root)[1] == {"seed": 5}


@pytest.mark.parametrize("kwargs, needle", [
    ({"fps": 50}, "fps: dataset 100, asked 50"),
    ({"robot_type": "other"}, "robot type"),
    ({"features": dataset_features(use_video=True, video_size=(8, 8))},
     "not in the dataset: observation.images.microscope"),
])
def test_resume_refuses_mismatch(three: Path, kwargs: dict, needle: str) -> None:
    with pytest.raises(DatasetError, match="cannot resume") as err:
        EpisodeWriter.resume(three, REPO, **kwargs)
    assert needle in str(err.value)


def test_resume_refuses_other_shape(three: Path) -> None:
    feats = dataset_features()
    feats["observation.sclera_force"] = {**feats["observation.sclera_force"], "shape": (6,)}
    with pytest.raises(DatasetError, match=r"observation.sclera_force shape: dataset \(4,\)"):
        EpisodeWriter.resume(three, REPO, features=feats)


def test_create_refuses_existing(three: Path) -> None:
    with pytest.raises(DatasetError, match="already exists; pass --resume"):
        EpisodeWriter.create(three, REPO)


def test_bad_frame_is_a_dataset_error(tmp_path: Path) -> None:
    w = EpisodeWriter.create(tmp_path / "ds", REPO)
    fr = frames(1)[0]
    fr["observation.sclera_force"] = np.zeros(3, np.float32)
    with pytest.raises(DatasetError, match="does not fit the dataset"):
        w.add_frame(fr, "t")
    with pytest.raises(DatasetError, match="empty episode"):
        w.save_episode({})
    w.finalize()


def test_unstaged_interrupted_save_is_damage_that_repair_rolls_back(tmp_path: Path) -> None:
    """lerobot writing straight into the dataset (as sherlearn did before its saves were
    atomic: info.json rewritten, the parquet files not committed) is damage: refused, with
    `sherlearn repair`; repair restores the commit, then resume goes on."""
    from sherlearn.record.repair import repair

    root = tmp_path / "ds"
    write(root, [10, 10])
    w = EpisodeWriter.resume(root, REPO)
    for fr in frames(10, seed=9):
        w.add_frame(fr, "t")
    w._open().save_episode()  # lerobot's own writes, no staging, no commit (as if killed here)
    w._ds.writer.close_writer()  # release the file handle
    with pytest.raises(DatasetError, match="info.json is not the one last saved"):
        check_dataset(root)
    with pytest.raises(DatasetError, match="sherlearn repair --root"):
        load_dataset(root)
    with pytest.raises(DatasetError, match="sherlearn repair --root"):
        recover(root)
    res = repair(root)
    assert res.episodes == 2 and res.dropped == (2,)
    assert load_dataset(root).num_episodes == 2
    write(root, [5], resume=True)
    ds = load_dataset(root)
    assert ds.num_episodes == 3 and len(ds) == 25
    assert sorted(read_conditions(root)) == [0, 1, 2]


def test_missing_and_corrupt_datasets_are_clear_errors(three: Path, tmp_path: Path) -> None:
    import shutil

    with pytest.raises(DatasetError, match="does not exist"):
        load_dataset(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="meta/info.json is missing"):
        load_dataset(tmp_path / "empty")

    bad = tmp_path / "bad_info"
    shutil.copytree(three, bad)
    (bad / "meta/info.json").write_text("{not json")
    with pytest.raises(DatasetError, match="corrupt"):
        load_dataset(bad)

    trunc = tmp_path / "truncated"
    shutil.copytree(three, trunc)
    data = sorted((trunc / "data").rglob("*.parquet"))[-1]
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    (trunc / "meta/sherlearn.json").unlink()  # a foreign dataset: no commit to compare with
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        load_dataset(trunc)

    side = tmp_path / "bad_sidecar"
    shutil.copytree(three, side)
    (side / "meta/sherlearn.json").write_text("[")
    with pytest.raises(DatasetError, match="sherlearn.json is corrupt"):
        read_conditions(side)


def test_fast_save_writes_the_same_files_as_lerobot(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    files: list[dict[str, object]] = []
    for fast in (True, False):
        root = tmp_path / f"fast{fast}"
        write(root, [40, 7, 25], fast_save=fast)
        tables = {p.relative_to(root).as_posix(): pq.read_table(p)
                  for p in sorted(root.rglob("*.parquet"))}
        files.append({"tables": tables, "stats": json.loads((root / "meta/stats.json").read_text()),
                      "info": json.loads((root / "meta/info.json").read_text())})
    fast, stock = files
    assert list(fast["tables"]) == list(stock["tables"])  # type: ignore[call-overload]
    assert len([k for k in fast["tables"] if k.startswith("data/")]) == 3  # type: ignore[attr-defined]
    for rel, table in fast["tables"].items():  # type: ignore[attr-defined]
        other = stock["tables"][rel]  # type: ignore[index]
        assert table.equals(other), rel
        if rel.startswith("data/"):
            # the schema metadata differ only by the random fingerprint ``datasets.map`` adds
            metas = [json.loads(t.schema.metadata[b"huggingface"]) for t in (table, other)]
            metas[1].pop("fingerprint", None)
            assert metas[0] == metas[1], rel
    assert fast["stats"] == stock["stats"] and fast["info"] == stock["info"]


def test_arrow_columns_match_datasets_row_encoding() -> None:
    import datasets

    from sherlearn.record.fast_save import _arrow_columns

    feats = datasets.Features({
        "v": datasets.List(datasets.Value("float32"), length=3),
        "i": datasets.Value("int64"), "t": datasets.Value("float32"),
        "s": datasets.Value("string")})
    rng = np.random.default_rng(1)
    mapping = {"v": rng.standard_normal((50, 3)),  # float64 in, float32 out, as datasets does
               "i": np.arange(50), "t": rng.random(50).astype(np.float32), "s": ["x"] * 50}
    a = datasets.Dataset.from_dict(_arrow_columns(mapping, feats), features=feats)
    b = datasets.Dataset.from_dict(mapping, features=feats)
    assert a.data.table.equals(b.data.table)
    assert _arrow_columns(mapping, feats)["s"] is mapping["s"]  # not numeric: untouched


def test_state_only_episodes_close_in_place(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """No LeRobotDataset.resume between episodes; after each save, before finalize, plain
    lerobot loads every saved episode (what a SIGKILL at that moment would leave)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    def no_resume(*a: object, **k: object) -> None:
        raise AssertionError("a state-only writer must not reopen the dataset")

    root = tmp_path / "ds"
    w = EpisodeWriter.create(root, REPO)
    monkeypatch.setattr(LeRobotDataset, "resume", no_resume)
    for ep, n in enumerate((12, 30, 5)):
        for fr in frames(n, seed=ep):
            w.add_frame(fr, "t")
        w.save_episode({"seed": ep})
        check_dataset(root)
        ds = LeRobotDataset(REPO, root=root)
        assert ds.num_episodes == ep + 1 and len(ds) == sum((12, 30, 5)[: ep + 1])
    w.finalize()
    assert len(list((root / "data").rglob("*.parquet"))) == 3


def test_resume_plain_lerobot_dataset_keeps_its_file(tmp_path: Path) -> None:
    """A plain LeRobot dataset (lerobot's 100 MB files) is appended to in new files; its own
    file is left byte for byte."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "plain"
    ds = LeRobotDataset.create(repo_id=REPO, fps=100, root=root, features=dataset_features(),
                               robot_type="sher_pair", use_videos=False)
    for fr in frames(9):
        ds.add_frame({**fr, "task": "plain"})
    ds.save_episode()
    ds.finalize()
    (old,) = (root / "data").rglob("*.parquet")
    before = old.read_bytes()
    write(root, [6, 4], resume=True)
    assert old.read_bytes() == before
    loaded = load_dataset(root)
    assert loaded.num_episodes == 3 and len(loaded) == 19
    assert list(np.asarray(loaded.hf_dataset.with_format("numpy")["index"])) == list(range(19))


def test_sidecar_is_json_with_conditions(three: Path) -> None:
    side = json.loads((three / "meta/sherlearn.json").read_text())
    assert side["commit"]["total_episodes"] == 3
    assert set(side["conditions"]) == {"0", "1", "2"}


def test_prepare_next_holds_frames_while_reopening(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    w = EpisodeWriter.create(root, REPO)
    for fr in frames(5):
        w.add_frame(fr, "a")
    w.save_episode({"seed": 0})
    w.prepare_next()  # reopens in the background; these frames are held, then handed over
    second = frames(40, seed=1)
    for fr in second:
        w.add_frame(fr, "b")
    bad = {**second[0], "observation.pedal": np.zeros(3, np.float32)}
    with pytest.raises(DatasetError, match="frame 40 does not fit"):
        w.add_frame(bad, "b")
    assert w.save_episode({"seed": 1}) == 1
    w.prepare_next()
    w.add_frame(second[0], "c")  # dropped by finalize, as an unsaved episode is
    w.finalize()
    hf = load_dataset(root).hf_dataset.with_format("numpy")
    got = np.stack(hf["observation.state"])[np.asarray(hf["episode_index"]) == 1]
    np.testing.assert_array_equal(got, np.stack([f["observation.state"] for f in second]))
    assert load_dataset(root).num_episodes == 2


def test_checkpoint_every_n_commits_in_groups(tmp_path: Path) -> None:
    """checkpoint_every=3: episodes 0-2 commit together, 3-4 at finalize; every frame loads."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path / "ds"
    w = EpisodeWriter.create(root, REPO, checkpoint_every=3)
    lengths = (8, 5, 9, 4, 6)
    for ep, n in enumerate(lengths):
        for fr in frames(n, seed=ep):
            w.add_frame(fr, "t")
        w.save_episode({"seed": ep})
        if ep == 2:
            assert LeRobotDataset(REPO, root=root).num_episodes == 3
    w.finalize()
    ds = load_dataset(root)
    assert ds.num_episodes == 5 and len(ds) == sum(lengths)
    data = ds.hf_dataset.with_format("numpy")
    assert list(np.asarray(data["index"])) == list(range(sum(lengths)))
    assert sorted(read_conditions(root)) == list(range(5))


def test_resume_goes_on_without_features_added_since(tmp_path: Path) -> None:
    """A dataset recorded before a derived or report-only feature existed
    (sherlearn.features.OPTIONAL) resumes; its new episodes leave that key out; any other
    difference is still refused."""
    from sherlearn.features import OPTIONAL

    root = tmp_path / "old"
    old = {k: v for k, v in dataset_features().items() if k not in OPTIONAL}
    w = EpisodeWriter.create(root, REPO, features=old)
    for fr in frames(5):
        w.add_frame({k: v for k, v in fr.items() if k not in OPTIONAL}, "task 0")
    w.save_episode({"seed": 0})
    w.finalize()
    write(root, [4], resume=True)  # frames carry every feature of today
    ds = load_dataset(root, REPO)
    assert ds.meta.total_episodes == 2 and len(ds) == 9
    assert not OPTIONAL & set(ds.meta.features)
    bad = dataset_features()
    bad["observation.tip_force"] = {**bad["observation.tip_force"], "shape": (7,)}
    with pytest.raises(DatasetError, match="cannot resume"):
        EpisodeWriter.resume(root, REPO, features=bad)


def test_resume_a_dataset_from_before_the_state_held_the_force(tmp_path: Path) -> None:
    """A dataset whose observation.state is the older 29-element one (before the sclera force
    was appended to it) resumes; its new episodes write that prefix, element for element; a
    29-element state under other names is refused."""
    from sherlearn.features import LEGACY_STATE_DIM, STATE_NAMES
    from sherlearn.record.spec import legacy_state_feature

    root = tmp_path / "old"
    old = {**dataset_features(), "observation.state": legacy_state_feature()}
    w = EpisodeWriter.create(root, REPO, features=old)
    for fr in frames(5):
        w.add_frame({**fr, "observation.state": fr["observation.state"][:LEGACY_STATE_DIM]},
                    "task 0")
    w.save_episode({"seed": 0})
    w.finalize()
    new = frames(4, seed=1)
    write(root, [4], resume=True)  # frames of today: the 33-element state
    ds = load_dataset(root, REPO)
    assert ds.meta.total_episodes == 2 and len(ds) == 9
    assert tuple(ds.meta.features["observation.state"]["shape"]) == (LEGACY_STATE_DIM,)
    cols = ds.hf_dataset.with_format("numpy")
    got = np.stack(cols["observation.state"])[5:]
    want = np.stack([f["observation.state"][:LEGACY_STATE_DIM] for f in new])
    assert len(STATE_NAMES) > LEGACY_STATE_DIM
    np.testing.assert_array_equal(got, want)
    other = {**old, "observation.state": {**legacy_state_feature(),
                                          "names": list(STATE_NAMES[1:LEGACY_STATE_DIM + 1])}}
    root2 = tmp_path / "other"
    w = EpisodeWriter.create(root2, REPO, features=other)
    for fr in frames(3):
        w.add_frame({**fr, "observation.state": fr["observation.state"][:LEGACY_STATE_DIM]},
                    "task 0")
    w.save_episode({"seed": 0})
    w.finalize()
    with pytest.raises(DatasetError, match=r"cannot resume.*observation.state shape: "
                                           r"dataset \(29,\), asked \(33,\)"):
        EpisodeWriter.resume(root2, REPO)
