import numpy as np
import pandas as pd
import pytest

from crl_sb3.causal.dataset import (
    COLUMNS,
    DatasetError,
    collect_transitions,
    dataset_hash,
    load_dataset,
    save_dataset,
    state_index,
    validate_dataset,
)
from crl_sb3.envs.spaces import START_STATE


def test_record_follows_the_paper_and_the_env(data):
    assert tuple(data.columns) == COLUMNS
    assert len(data) == 20_000
    # forced rows are exactly GiveChoice, and GiveChoice only comes from the rule
    assert (data.loc[data["forced"], "A_t"] == 6).all()
    assert (data.loc[~data["forced"], "A_t"] < 6).all()
    # episodes start at step 0 in the start state; A_t1 is the next row's action in the episode
    starts = data[data["step"] == 0]
    assert (state_index(starts) == START_STATE).all()
    same_episode = data["episode"].to_numpy()[1:] == data["episode"].to_numpy()[:-1]
    np.testing.assert_array_equal(data["A_t1"].to_numpy()[:-1][same_episode], data["A_t"].to_numpy()[1:][same_episode])
    assert data["A_t1"].isna().sum() == (~same_episode).sum() + 1
    # the next state of a row is the state of the next row within an episode
    np.testing.assert_array_equal(state_index(data, "t1")[:-1][same_episode], state_index(data)[1:][same_episode])


def test_collection_is_seeded():
    a = collect_transitions(500, seed=3)
    b = collect_transitions(500, seed=3)
    c = collect_transitions(500, seed=4)
    pd.testing.assert_frame_equal(a, b)
    assert not a.equals(c)
    assert dataset_hash(a) == dataset_hash(b) != dataset_hash(c)


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_save_load_roundtrip(tmp_path, suffix):
    df = collect_transitions(300, seed=1)
    path = save_dataset(df, tmp_path / f"d{suffix}")
    back = load_dataset(path)
    pd.testing.assert_frame_equal(back, validate_dataset(df))
    assert dataset_hash(back) == dataset_hash(df)
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.drop(columns=["Reward"]), r"missing \['Reward'\]"),
        (lambda d: d.assign(extra=1), r"extra \['extra'\]"),
        (lambda d: d.iloc[0:0], "empty"),
        (lambda d: d.assign(Reward=d["Reward"].where(d.index != 5)), "'Reward' has a missing"),
        (lambda d: d.assign(E_t=d["E_t"].where(d.index != 7, 2)), r"'E_t' has value 2.* at row 7"),
        (lambda d: d.assign(A_t=d["A_t"].astype(object).where(d.index != 3, "Comfort")), "'A_t' has a non-numeric"),
        (lambda d: d.assign(Reward=d["Reward"].where(d.index != 2, np.inf)), "non-finite"),
    ],
)
def test_schema_check_names_the_problem(mutate, message):
    df = collect_transitions(200, seed=2)
    with pytest.raises(DatasetError, match=message):
        validate_dataset(mutate(df))


def test_load_rejects_corrupt_files(tmp_path):
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    with pytest.raises(DatasetError, match="cannot be read as parquet"):
        load_dataset(tmp_path / "bad.parquet")
    (tmp_path / "bad.txt").write_text("x")
    with pytest.raises(DatasetError, match=r"\.parquet or \.csv"):
        load_dataset(tmp_path / "bad.txt")
    with pytest.raises(FileNotFoundError):
        load_dataset(tmp_path / "missing.csv")
    df = collect_transitions(50, seed=0).drop(columns=["forced"])
    df.to_csv(tmp_path / "cols.csv", index=False)
    with pytest.raises(DatasetError, match=r"cols.csv: .*missing \['forced'\]"):
        load_dataset(tmp_path / "cols.csv")


def test_bad_step_counts():
    with pytest.raises(ValueError, match="positive integer"):
        collect_transitions(0, seed=0)
