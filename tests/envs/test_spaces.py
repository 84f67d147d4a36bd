import numpy as np
import pytest

from crl_sb3.envs.spaces import (
    ACTION_NAMES,
    START_STATE,
    STATE_LABELS,
    action_index,
    decode,
    encode,
    state_index,
    validate_action,
)


def test_index_order_matches_the_original_simulator():
    # 6*RP + 2*(E+1) + C: NR_Neg_No, NR_Neg_Yes, NR_Neu_No, ..., RR_Pos_Yes
    assert STATE_LABELS[:4] == ("NR_Neg_No", "NR_Neg_Yes", "NR_Neu_No", "NR_Neu_Yes")
    assert STATE_LABELS[6] == "IR_Neg_No"
    assert STATE_LABELS[17] == "RR_Pos_Yes"
    assert STATE_LABELS[START_STATE] == "NR_Neu_No"
    assert len(set(STATE_LABELS)) == 18
    assert ACTION_NAMES == (
        "EasyPrompt",
        "ModeratePrompt",
        "DifficultPrompt",
        "Repeat",
        "Explain",
        "Comfort",
        "GiveChoice",
    )


@pytest.mark.parametrize("index", range(18))
def test_encode_decode_roundtrip(index):
    st = decode(index)
    assert encode(st.relevance, st.emotion, st.confusion) == index == st.flat_index
    assert state_index(st.label) == index


def test_encode_matches_formula():
    for rp in (0, 1, 2):
        for e in (-1, 0, 1):
            for c in (0, 1):
                assert encode(rp, e, c) == 6 * rp + 2 * (e + 1) + c


@pytest.mark.parametrize("bad", [-1, 18, 2.5, "3"])
def test_decode_rejects_bad_indices(bad):
    with pytest.raises((ValueError, TypeError)):
        decode(bad)


def test_encode_rejects_bad_components():
    with pytest.raises(ValueError, match="invalid state components"):
        encode(3, 0, 0)
    with pytest.raises(ValueError, match="invalid state components"):
        encode(0, 2, 0)


def test_labels_and_names_resolve():
    assert action_index("Explain") == 4
    assert action_index(6) == 6
    with pytest.raises(ValueError, match="unknown action 'Dance'"):
        action_index("Dance")
    with pytest.raises(ValueError, match="unknown state label"):
        state_index("XX_Neu_No")


@pytest.mark.parametrize("good", [0, 6, np.int64(3), np.array(2), np.array([5])])
def test_validate_action_accepts_integers(good):
    assert validate_action(good) == int(np.asarray(good).reshape(()))


@pytest.mark.parametrize(
    ("bad", "error", "message"),
    [
        (7, ValueError, r"must be in \[0, 7\), got 7"),
        (-1, ValueError, r"must be in \[0, 7\), got -1"),
        (1.0, TypeError, "must be an integer"),
        ("2", TypeError, "must be an integer"),
        (True, TypeError, "must be an integer"),
        (None, TypeError, "must be an integer"),
        (np.array([1, 2]), ValueError, r"shape \(2,\)"),
        (np.array(1.5), TypeError, "dtype float64"),
    ],
)
def test_validate_action_rejects_bad_input(bad, error, message):
    with pytest.raises(error, match=message):
        validate_action(bad)
