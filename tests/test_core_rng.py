"""sc_rng, the project's one seeded generator (core/c/sc_rng.h), through its binding: its published
definition (splitmix64 seeding, xoshiro256**, polar normals) reproduced by an independent Python version,
the splitmix64 reference value, and the statistics of its normal variates."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from rng_reference import Xoshiro256ss, splitmix64
from subcontact.core import _plant_c


def test_splitmix64_seeding_gives_the_reference_value():
    """splitmix64 from state 0 first outputs 0xE220A8397B1DCDAF (the algorithm's reference sequence), and
    sc_rng_seed puts its four outputs into the xoshiro256** state."""
    assert splitmix64(0)[1] == 0xE220A8397B1DCDAF
    s0, s1, s2, s3 = struct.unpack("<4Q", _plant_c.Rng(0).state()[:32])
    assert s0 == 0xE220A8397B1DCDAF
    assert [s0, s1, s2, s3] == Xoshiro256ss(0).s


@pytest.mark.parametrize("seed", [0, 1, 42, 2 ** 63 + 5, -1])
def test_generator_equals_its_published_definition(seed):
    c, ref = _plant_c.Rng(seed), Xoshiro256ss(seed)
    assert [c.next_u64() for _ in range(50)] == [ref.next() for _ in range(50)]
    assert [c.uniform() for _ in range(50)] == [ref.uniform() for _ in range(50)]
    assert [c.normal() for _ in range(101)] == [ref.normal() for _ in range(101)]


def test_a_negative_seed_is_taken_modulo_2_to_the_64():
    assert _plant_c.Rng(-1).next_u64() == _plant_c.Rng(2 ** 64 - 1).next_u64()


def test_state_copy_continues_the_same_stream():
    a = _plant_c.Rng(7)
    a.normal()                      # leaves a spare normal in the state
    b = _plant_c.Rng(0)
    b.set_state(a.state())
    assert [a.normal() for _ in range(9)] == [b.normal() for _ in range(9)]
    with pytest.raises(ValueError, match="bytes"):
        b.set_state(b"short")


def test_normal_variates_have_the_standard_normal_distribution():
    """200000 variates: mean, variance, skewness and excess kurtosis within 5 standard errors of N(0, 1)'s,
    and the Kolmogorov-Smirnov distance to its CDF below the 0.1 % critical value 1.95 / sqrt(n)."""
    r = _plant_c.Rng(12345)
    n = 200_000
    z = np.array([r.normal() for _ in range(n)])
    se = 1.0 / math.sqrt(n)
    assert abs(z.mean()) < 5 * se
    assert abs(z.var() - 1.0) < 5 * math.sqrt(2.0) * se
    assert abs(((z - z.mean()) ** 3).mean() / z.std() ** 3) < 5 * math.sqrt(6.0) * se
    assert abs(((z - z.mean()) ** 4).mean() / z.var() ** 2 - 3.0) < 5 * math.sqrt(24.0) * se
    zs = np.sort(z)
    cdf = 0.5 * (1.0 + np.array([math.erf(x / math.sqrt(2.0)) for x in zs]))
    ks = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert ks < 1.95 / math.sqrt(n)
