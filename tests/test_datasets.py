"""Training sets (SPEC section 6): quotas, augmentation fill, counts, determinism."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from synthetic_records import make_records, write_records

from selfnav.data.images import AUGMENT_BELOW
from selfnav.data.training_sets import build_training_set, folder_quotas, open_records
from selfnav.vocabulary import DECISIONS, FOLDERS, SECTORS


@pytest.fixture(scope="module")
def records_dir(tmp_path_factory):
    table = pa.concat_tables([make_records(160, seed=3), make_records(60, seed=4, source="expert")])
    return write_records(tmp_path_factory.mktemp("records"), table, shards=3)


def _per_decision(quotas):
    return {d: sum(quotas[f"{s}_{d}"] for s in SECTORS) for d in DECISIONS}


@pytest.mark.parametrize("bias", [0, 10, 30, 50, 90])
def test_biased_quotas_keep_20000_per_decision(bias):
    q = folder_quotas("biased", bias)
    assert _per_decision(q) == dict.fromkeys(DECISIONS, 20_000)
    assert sum(q.values()) == 60_000


def test_bias_30_takes_its_share_from_the_goal_sectors():
    q = folder_quotas("biased", 30)
    # 30 % of 20,000 from the goal sectors, the other 70 % split over all four.
    assert q["N_STRAIGHT"] == 6000 + 3500
    assert q["E_LEFT"] == q["S_LEFT"] == 3000 + 3500
    assert q["W_RIGHT"] == q["S_RIGHT"] == 3000 + 3500
    assert q["E_STRAIGHT"] == q["N_LEFT"] == q["W_LEFT"] == q["E_RIGHT"] == 3500


def test_bias_zero_supervised_and_collision_avoidance_are_5000_per_folder():
    for q in (
        folder_quotas("biased", 0),
        folder_quotas("supervised"),
        folder_quotas("collision-avoidance"),
    ):
        assert q == dict.fromkeys(FOLDERS, 5000)


def test_bad_kind_and_bias_are_clear_errors():
    with pytest.raises(ValueError, match="unknown training-set kind"):
        folder_quotas("mystery")
    with pytest.raises(ValueError, match="percentage"):
        folder_quotas("biased", 120)


def test_set_fills_short_folders_by_augmentation_and_reports_counts(records_dir):
    data = build_training_set(records_dir, rows=2, kind="biased", bias_percent=30, per_decision=400)
    assert len(data) == 1200
    assert data.images.shape == (1200, 2, 67) and data.images.dtype == np.uint8
    quotas = folder_quotas("biased", 30, 400)
    for name, c in data.counts.items():
        assert c["quota"] == quotas[name]
        assert c["used"] == min(c["available"], c["quota"])
        assert c["used"] + c["augmented"] == c["quota"]
    assert data.augmented.sum() == sum(c["augmented"] for c in data.counts.values()) > 0
    assert data.summary["counts"] == data.counts
    assert "N_STRAIGHT" in data.table()
    # Labels follow the folder's decision.
    folder_decisions = np.array([DECISIONS.index(f.split("_")[1]) for f in FOLDERS])
    assert (data.labels == folder_decisions[data.folders]).all()


def test_augmented_images_only_brighten_dark_lidar_pixels(records_dir):
    plain = build_training_set(records_dir, rows=2, per_decision=400, seed=5)
    aug = plain.images[plain.augmented]
    assert len(aug)
    # Every augmented image comes from a real one of its folder: compass row unchanged,
    # lidar pixels >= 200 unchanged, the others raised by 0..9.
    real = plain.images[~plain.augmented]
    for img, folder in zip(aug[:20], plain.folders[plain.augmented][:20], strict=True):
        same_folder = real[plain.folders[~plain.augmented] == folder]
        same_top = same_folder[(same_folder[:, 0] == img[0]).all(axis=1)]
        diffs = img[1].astype(int) - same_top[:, 1].astype(int)
        ok = ((diffs >= 0) & (diffs <= 9)).all(axis=1) & (
            (diffs == 0) | (same_top[:, 1] < AUGMENT_BELOW)
        ).all(axis=1)
        assert ok.any()


def test_same_seed_same_set_other_seed_other_set(records_dir):
    a = build_training_set(records_dir, rows=1, per_decision=300, seed=7)
    b = build_training_set(records_dir, rows=1, per_decision=300, seed=7)
    c = build_training_set(records_dir, rows=1, per_decision=300, seed=8)
    assert a.images.shape == (900, 1, 67)
    assert np.array_equal(a.images, b.images) and np.array_equal(a.labels, b.labels)
    assert not np.array_equal(a.images, c.images)


def test_sources_are_kept_apart(records_dir):
    expert = open_records(records_dir, sources=("expert",))
    unsup = open_records(records_dir, sources=("unsupervised",))
    assert 0 < len(expert.sector) < len(unsup.sector)
    data = build_training_set(expert, rows=2, kind="supervised", per_decision=40)
    assert data.summary["kind"] == "supervised"
    assert set(c["quota"] for c in data.counts.values()) == {10}


def test_an_empty_folder_is_named_in_the_error(records_dir):
    only_north = {"N_STRAIGHT": 10, "S_STRAIGHT": 10}
    table = make_records(20, seed=9)
    keep = pa.compute.equal(table["sector"], "N")
    with pytest.raises(ValueError, match="S_STRAIGHT"):
        build_training_set(table.filter(keep), rows=2, quotas=only_north)


def test_missing_or_foreign_directories_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="no such records directory"):
        build_training_set(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="no record shards"):
        build_training_set(tmp_path)
