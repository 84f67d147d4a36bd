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


# --- clear errors (issue 12) ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        # 1e308 used to pass and fail as "Input y contains NaN" deep inside the CATE fit
        (
            lambda d: d.assign(Reward=d["Reward"].where(~d.index.isin([4, 9]), 1e308)),
            r"column 'Reward' has 2 absurdly large \(\|value\| > 1e\+06\) value\(s\) in 200 rows "
            r"\(first at row 4: 1e\+308\)",
        ),
        (
            lambda d: d.assign(Reward=d["Reward"].where(d.index != 3, -2e6)),
            r"'Reward' has 1 absurdly large .* -2000000\.0",
        ),
        (
            lambda d: d.assign(Reward=d["Reward"].where(d.index != 2, np.inf)),
            r"'Reward' has 1 non-finite \(inf or NaN\) value\(s\) in 200 rows \(first at row 2: inf\)",
        ),
        (
            lambda d: d.assign(step=d["step"].where(d.index != 6, -1)),
            r"'step' has 1 not a whole number in \[0, 2\*\*53\] .* row 6",
        ),
        (
            lambda d: d.assign(episode=d["episode"] + 0.5),
            r"'episode' has 200 not a whole number in \[0, 2\*\*53\] .* row 0: 0\.5",
        ),
        (
            lambda d: d.assign(step=d["step"].astype(float).where(d.index != 1, 1e300)),
            r"'step' has 1 not a whole number in \[0, 2\*\*53\] value\(s\) in 200 rows \(first at row 1: 1e\+300\)",
        ),
    ],
)
def test_free_numeric_columns_are_checked(mutate, message):
    df = collect_transitions(200, seed=2)
    with pytest.raises(DatasetError, match=message):
        validate_dataset(mutate(df))


def test_rewards_up_to_the_limit_are_kept():
    df = collect_transitions(50, seed=0).assign(Reward=1e6)
    assert validate_dataset(df)["Reward"].max() == 1e6


@pytest.mark.parametrize(
    ("make", "name", "message"),
    [
        (lambda p: p.mkdir(), "d.csv", r"d\.csv: is a folder, expected a dataset file \(\.parquet or \.csv\)"),
        (lambda p: p.mkdir(), "d.parquet", r"d\.parquet: is a folder"),
        (
            lambda p: p.write_bytes(b"RP_t,E_t\n\xff\xfe,1\n"),
            "d.csv",
            r"d\.csv: is not UTF-8 text \(byte 0xff at offset 9\)",
        ),
    ],
)
def test_unusable_dataset_files_get_one_line_errors(tmp_path, make, name, message):
    path = tmp_path / name
    make(path)
    with pytest.raises(DatasetError, match=message):
        load_dataset(path)
