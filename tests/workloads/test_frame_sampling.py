"""Frame sampling: tile choice, the stream tiles inside them, and the ratio estimator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from streamray_des.kernel.errors import BadInputError
from workloads.frame_sampling import (
    choose_tiles,
    default_tile_count,
    extrapolate,
    parse_tiles,
    sampling_tile_size,
)
from workloads.tracer import image_tiles


def test_default_tile_count_formula() -> None:
    # K0 = (1.96 * 0.25 / 0.05)^2 = 96.04; K = ceil(K0 / (1 + (K0 - 1) / T))
    assert default_tile_count(256) == math.ceil(96.04 / (1 + 95.04 / 256)) == 71
    assert default_tile_count(16) == 16  # a small frame is traced whole
    assert default_tile_count(40) == 30  # floor of 30 tiles
    assert default_tile_count(10**9) == 97


def test_parse_tiles() -> None:
    assert parse_tiles("all") is None and parse_tiles("ALL") is None
    assert parse_tiles("12") == 12
    for bad in ("0", "-3", "many"):
        with pytest.raises(BadInputError, match="--tiles"):
            parse_tiles(bad)


def test_sampling_tile_is_the_lcm() -> None:
    assert sampling_tile_size([(32, 32), (64, 64)]) == (64, 64)
    assert sampling_tile_size([(48, 32), (32, 32)]) == (96, 32)


def test_choice_is_seeded_without_replacement() -> None:
    a = choose_tiles(1024, 1024, (64, 64), 20, seed=4)
    assert a == choose_tiles(1024, 1024, (64, 64), 20, seed=4)
    assert a.tile_indices != choose_tiles(1024, 1024, (64, 64), 20, seed=5).tile_indices
    assert len(set(a.tile_indices)) == 20 and list(a.tile_indices) == sorted(a.tile_indices)
    assert a.total_tiles == 256 and not a.complete
    whole = choose_tiles(100, 70, (64, 64), None, seed=0)
    assert whole.complete and whole.sampled_pixels == 7000
    assert "whole frame" in whole.describe() and "x 12.8" in a.describe()


def test_streams_tile_the_chosen_pixels() -> None:
    sample = choose_tiles(200, 130, (64, 64), 5, seed=1)
    for size in ((32, 32), (64, 64), (16, 64)):
        streams = sample.streams(size)
        grid = image_tiles(200, 130, size)
        assert all(grid[i] == tile for i, tile in streams)
        assert sum(t.pixel_count for _, t in streams) == sample.sampled_pixels
        covered = np.zeros((130, 200), int)
        for _, t in streams:
            covered[t.y0 : t.y0 + t.height, t.x0 : t.x0 + t.width] += 1
        assert covered.max() == 1


def test_extrapolation_exact_and_equal_tiles() -> None:
    whole = choose_tiles(128, 128, (64, 64), None, seed=0)
    estimate = extrapolate([1.0, 2.0, 3.0, 4.0], [4096] * 4, whole)
    assert estimate.exact and estimate.value == 10.0 and estimate.low == estimate.high
    part = choose_tiles(256, 256, (64, 64), 4, seed=0)
    estimate = extrapolate([1.0, 2.0, 3.0, 6.0], [4096] * 4, part)
    assert estimate.value == pytest.approx(12 * 16 / 4)
    # equal tiles: the interval is the textbook SRSWOR one for T times the mean
    half = 1.959963984540054 * 16 * math.sqrt((1 - 4 / 16) * np.var([1, 2, 3, 6], ddof=1) / 4)
    assert estimate.high - estimate.value == pytest.approx(half)


def test_interval_coverage_by_simulation() -> None:
    """Over many seeded draws the 95% interval covers the true total about 95% of the time."""
    rng = np.random.default_rng(11)
    population = rng.gamma(4.0, 1.0, 256)  # per-tile totals, CV 0.5
    truth = population.sum()
    covered = 0
    draws = 800
    for seed in range(draws):
        sample = choose_tiles(1024, 1024, (64, 64), 40, seed)
        est = extrapolate(population[list(sample.tile_indices)], [4096] * 40, sample)
        covered += est.low <= truth <= est.high
    assert 0.91 <= covered / draws <= 0.98
