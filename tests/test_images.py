"""Scans as the paper's 1x67 and 2x67 uint8 images (SPEC section 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from selfnav import LidarConfig, augment, downsample, scan_to_image

BEAMS = 667
COLUMN_ANGLES_DEG = -120.0 + np.arange(0, BEAMS, 10) * (240.0 / 666.0)


def ranges_with(values_at_columns: dict[int, float], fill: float = 3.0) -> np.ndarray:
    """667 ranges, ``fill`` everywhere, with the sampled beam of some columns set."""
    r = np.full(BEAMS, fill)
    for column, value in values_at_columns.items():
        r[10 * column] = value
    return r


def lidar_pixels(ranges, **kwargs) -> np.ndarray:
    return scan_to_image(ranges, 0.0, rows=1, **kwargs)[0]


# -- downsampling ----------------------------------------------------------------------


def test_stride_takes_every_tenth_beam_from_beam_0_to_660():
    r = np.arange(BEAMS, dtype=float)
    out = downsample(r, "stride")
    assert out.shape == (67,)
    np.testing.assert_array_equal(out, np.arange(0, 661, 10))


def test_min_takes_the_nearest_of_each_ten_beam_window():
    r = np.arange(BEAMS, 0, -1, dtype=float)  # decreasing: the window minimum is its last beam
    out = downsample(r, "min")
    assert out.shape == (67,)
    expected = [r[k : k + 10].min() for k in range(0, BEAMS, 10)]
    np.testing.assert_array_equal(out, expected)
    assert out[-1] == r[660:].min()  # the last window holds beams 660..666


def test_min_ignores_nan_unless_the_whole_window_is_invalid():
    r = np.full(BEAMS, 4.0)
    r[0:9] = np.nan
    r[9] = 2.5  # window 0: nine NaN and one real range
    r[10:20] = np.nan  # window 1: all invalid
    r[25] = -np.inf  # window 2: too close counts as nearest
    r[33] = np.inf
    out = downsample(r, "min")
    assert out[0] == 2.5
    assert np.isnan(out[1])
    assert out[2] == -np.inf
    assert out[3] == 4.0


def test_min_catches_a_thin_obstacle_between_sampled_beams():
    r = np.full(BEAMS, 5.0)
    r[335] = 0.8
    assert np.all(lidar_pixels(r) == lidar_pixels(np.full(BEAMS, 5.0)))
    pixels = lidar_pixels(r, downsampling="min")
    assert pixels[33] == round(255 * 0.8 / 5.6)


def test_downsampling_works_on_batches():
    batch = np.random.default_rng(0).uniform(0, 6, (5, BEAMS))
    for method in ("stride", "min"):
        out = downsample(batch, method)
        assert out.shape == (5, 67)
        for row, single in zip(out, batch, strict=True):
            np.testing.assert_array_equal(row, downsample(single, method))


def test_unknown_downsampling_is_rejected():
    with pytest.raises(ValueError, match="downsampling"):
        downsample(np.ones(BEAMS), "max")


# -- the lidar row ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "pixel"),
    [
        (math.inf, 255),
        (-math.inf, 0),
        (math.nan, 255),
        (5.6, 255),
        (9.0, 255),
        (2.8, 128),  # 127.5 rounds half up
        (0.0, 0),
        (1.0, 46),  # 45.54
        (4.2, 191),  # 191.25
        (0.3, 14),  # 13.66
    ],
)
def test_lidar_pixel_mapping(value, pixel):
    pixels = lidar_pixels(ranges_with({20: value}))
    assert pixels[20] == pixel
    assert pixels[19] == round(255 * 3.0 / 5.6)


def test_lidar_pixels_round_half_up_not_to_even():
    # With a 255 m range each metre is one grey level, so x.5 m is exactly x.5 levels.
    cfg = LidarConfig(max_range_m=255.0)
    r = ranges_with({0: 0.5, 1: 1.5, 2: 2.5, 3: 3.5, 4: 100.49})
    pixels = scan_to_image(r, 0.0, rows=1, lidar=cfg)[0]
    assert list(pixels[:5]) == [1, 2, 3, 4, 100]


def test_lidar_row_is_monotonic_in_range():
    r = np.linspace(0.0, 6.0, BEAMS)
    pixels = lidar_pixels(r).astype(int)
    assert np.all(np.diff(pixels) >= 0)
    assert pixels[0] == 0 and pixels[-1] == 255


# -- the compass row -------------------------------------------------------------------


def compass_pixels(bearing: float, goal: float = 0.0) -> np.ndarray:
    return scan_to_image(np.full(BEAMS, 3.0), bearing, goal_bearing_deg=goal, rows=2)[0]


def test_column_pointing_at_the_goal_is_white_and_away_is_black():
    # Beam 0 points 120 deg clockwise of forward (bearing + 120): facing 240 it points north.
    assert compass_pixels(240.0)[0] == 255
    assert compass_pixels(60.0)[0] == 0  # 60 + 120 = 180: straight away from north
    # The last column (beam 660, 117.84 deg CCW) points north when facing 117.84.
    assert compass_pixels(float(COLUMN_ANGLES_DEG[-1]))[-1] == 255


def test_compass_hand_computed_values_facing_100_deg():
    # Facing bearing 100: column 0 points at 220 (off 140 -> 255 * 40 / 180 = 56.67 -> 57);
    # column 66 points at 100 - 117.84 = -17.84 (-> 255 * (1 - 17.84 / 180) = 229.73 -> 230).
    pixels = compass_pixels(100.0)
    assert pixels[0] == 57
    assert pixels[66] == 230


def test_compass_row_follows_the_goal_bearing():
    # Goal east (90): facing east, column 0 points at 210, 120 deg off the goal -> 85.
    pixels = compass_pixels(90.0, goal=90.0)
    assert pixels[0] == 85
    assert pixels[0] == compass_pixels(0.0, goal=0.0)[0]  # only the offset matters
    assert compass_pixels(330.0, goal=90.0)[0] == 255  # 330 + 120 = 450 = 90


@settings(max_examples=100, deadline=None)
@given(bearing=st.floats(0.0, 360.0), goal=st.floats(-360.0, 360.0))
def test_compass_row_matches_the_spec_formula(bearing, goal):
    pointing = bearing - COLUMN_ANGLES_DEG
    off = np.abs((pointing - goal + 180.0) % 360.0 - 180.0)
    expected = 255.0 * (1.0 - off / 180.0)
    got = compass_pixels(bearing, goal).astype(float)
    # Away from rounding ties the pixel is the rounded formula exactly.
    clear = np.abs(expected - np.floor(expected) - 0.5) > 1e-6
    np.testing.assert_array_equal(got[clear], np.floor(expected[clear] + 0.5))


def test_compass_row_is_brightest_at_the_column_nearest_the_goal():
    for bearing in (0.0, 45.0, 300.0):
        pixels = compass_pixels(bearing)
        pointing = (bearing - COLUMN_ANGLES_DEG) % 360
        nearest = np.argmin(np.minimum(pointing, 360 - pointing))
        assert pixels[nearest] == pixels.max()


# -- shapes and batches ----------------------------------------------------------------


def test_one_row_and_two_row_shapes_and_dtype():
    r = np.full(BEAMS, 2.0)
    one = scan_to_image(r, 10.0, rows=1)
    two = scan_to_image(r, 10.0, rows=2)
    assert one.shape == (1, 67) and two.shape == (2, 67)
    assert one.dtype == np.uint8 and two.dtype == np.uint8
    np.testing.assert_array_equal(two[1], one[0])  # compass on top, lidar below
    assert scan_to_image(r, 10.0).shape == (2, 67)  # 2x67 by default


def test_batch_form_equals_one_image_at_a_time():
    rng = np.random.default_rng(1)
    ranges = rng.uniform(0.0, 7.0, (6, BEAMS))
    bearings = rng.uniform(0.0, 360.0, 6)
    for rows in (1, 2):
        batch = scan_to_image(ranges, bearings, goal_bearing_deg=30.0, rows=rows)
        assert batch.shape == (6, rows, 67)
        assert batch.dtype == np.uint8
        for image, r, b in zip(batch, ranges, bearings, strict=True):
            np.testing.assert_array_equal(image, scan_to_image(r, b, 30.0, rows=rows))


@pytest.mark.parametrize("length", [666, 668, 67, 0])
def test_wrong_number_of_ranges_is_rejected(length):
    with pytest.raises(ValueError, match="667"):
        scan_to_image(np.ones(length), 0.0)


def test_bad_rows_and_bearings_are_rejected():
    with pytest.raises(ValueError, match="rows"):
        scan_to_image(np.ones(BEAMS), 0.0, rows=3)
    with pytest.raises(ValueError, match="bearing"):
        scan_to_image(np.ones(BEAMS), math.nan, rows=2)


# -- augmentation ----------------------------------------------------------------------


def sample_images() -> np.ndarray:
    rng = np.random.default_rng(2)
    ranges = rng.uniform(0.0, 7.0, (200, BEAMS))
    return scan_to_image(ranges, rng.uniform(0, 360, 200), rows=2)


def test_augmentation_adds_0_to_9_to_lidar_pixels_below_200_only():
    images = sample_images()
    out = augment(images, np.random.default_rng(0))
    assert out.shape == images.shape and out.dtype == np.uint8
    np.testing.assert_array_equal(out[:, 0], images[:, 0])  # the compass row is untouched
    before, after = images[:, 1].astype(int), out[:, 1].astype(int)
    low = before < 200
    added = after - before
    assert np.all(added[~low] == 0)
    assert added[low].min() == 0 and added[low].max() == 9
    assert set(np.unique(added[low])) == set(range(10))


def test_augmentation_is_seeded_and_returns_a_new_array():
    images = sample_images()
    copy = images.copy()
    a = augment(images, np.random.default_rng(5))
    b = augment(images, np.random.default_rng(5))
    c = augment(images, np.random.default_rng(6))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(images, copy)  # the input is left alone


def test_augmentation_of_1x67_images_changes_their_only_row():
    image = scan_to_image(np.full(BEAMS, 1.0), 0.0, rows=1)  # every pixel 46
    out = augment(image, np.random.default_rng(0))
    assert out.shape == (1, 67)
    assert np.all((out >= 46) & (out <= 55))
    assert not np.array_equal(out, image)


def test_augmentation_never_wraps_around():
    image = np.full((1, 67), 199, dtype=np.uint8)
    out = augment(image, np.random.default_rng(0))
    assert out.min() >= 199 and out.max() <= 208


def test_one_bearing_per_scan_is_required():
    with pytest.raises(ValueError, match="one bearing per scan"):
        scan_to_image(np.full(667, 3.0), np.array([0.0, 90.0]), rows=2)
