"""Philox4x32-10 (gsl_mujoco/philox.py): the known answers of the Random123 distribution, the
distributions drawn from it, and streams that are the worlds' own."""
import numpy as np
import pytest

from gsl_mujoco.philox import Streams, philox_words

# Random123's kat_vectors for philox4x32 with 10 rounds: counter, key -> output
KNOWN = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
     (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1)),
]


def test_known_answers():
    got = philox_words([c for c, _, _ in KNOWN], [k for _, k, _ in KNOWN])
    np.testing.assert_array_equal(got, np.array([o for _, _, o in KNOWN], dtype=np.uint32))


def test_uniform_and_normal_moments():
    s = Streams(7, 2)
    u = s.uniform([0, 1], 200_000).numpy()
    z = s.normal([0, 1], 200_000).numpy()
    assert u.min() >= 0.0 and u.max() < 1.0
    np.testing.assert_allclose(u.mean(axis=1), 0.5, atol=3e-3)            # sd of the mean 6.5e-4
    np.testing.assert_allclose(u.var(axis=1), 1 / 12, atol=2e-3)
    np.testing.assert_allclose(z.mean(axis=1), 0.0, atol=1e-2)            # sd 2.2e-3
    np.testing.assert_allclose(z.std(axis=1), 1.0, atol=1e-2)
    assert abs(np.corrcoef(u[0], u[1])[0, 1]) < 1e-2                       # two worlds' streams
    assert abs(np.corrcoef(u[0, :-1], u[0, 1:])[0, 1]) < 1e-2              # neighbours in one draw


def test_a_world_draws_the_same_whatever_the_others_do():
    """A world's numbers depend on its seed and its own draws only; reseeding restarts it."""
    a, b = Streams([3, 4, 5], 3), Streams([3, 9, 5], 3)
    first = a.uniform([0, 1, 2], 5).numpy()
    np.testing.assert_array_equal(b.uniform([2, 0], 5).numpy(), first[[2, 0]])
    assert not np.any(b.uniform([1], 5).numpy() == first[1])
    second = a.uniform([2], 5).numpy()                      # a new draw: new numbers
    assert not np.any(second == first[2])
    a.reseed([2], [5])
    np.testing.assert_array_equal(a.uniform([2], 5).numpy(), first[[2]])
    with pytest.raises(ValueError, match="seed has 2 entries"):
        Streams([1, 2], 3)


def test_every_world_at_once_equals_the_rows_in_order():
    """rows=None draws for every world what rows 0..n-1 draw, and advances every stream alike."""
    a, b = Streams([3, 4, 5], 3), Streams([3, 4, 5], 3)
    for draw in ("normal", "uniform", "normal"):
        np.testing.assert_array_equal(getattr(a, draw)(None, 7).numpy(), getattr(b, draw)([0, 1, 2], 7).numpy())
    np.testing.assert_array_equal(a.calls.numpy(), [3, 3, 3])
    np.testing.assert_array_equal(a.uniform([1], 4).numpy(), b.uniform([1], 4).numpy())


def test_a_world_listed_twice_draws_one_row_twice_and_advances_once():
    """rows with a repeat: the same numbers in both rows and one call more for that world (as
    torch's calls[rows] += 1), so its next draw is what a single listing would have given next."""
    a, b = Streams([3, 4, 5], 3), Streams([3, 4, 5], 3)
    twice = a.normal([1, 2, 1], 6).numpy()
    np.testing.assert_array_equal(twice[0], twice[2])
    np.testing.assert_array_equal(twice[:2], b.normal([1, 2], 6).numpy())
    np.testing.assert_array_equal(a.calls.numpy(), [0, 1, 1])
    np.testing.assert_array_equal(a.uniform([1], 3).numpy(), b.uniform([1], 3).numpy())


@pytest.mark.parametrize("rows", [None, [2, 0]])
def test_draws_at_once_equal_the_calls_one_after_another(rows):
    """draws(rows, ...) gives what uniform and normal give called in turn, skips a draw of no numbers
    as those calls do, and leaves the streams where the calls leave them."""
    a, b = Streams([3, 4, 5], 3), Streams([3, 4, 5], 3)
    kinds = [("uniform", 1), ("normal", 12), ("uniform", 0), ("uniform", 7), ("normal", 5)]
    together = a.draws(rows, *kinds)
    for (kind, m), got in zip(kinds, together):
        np.testing.assert_array_equal(got.numpy(), getattr(b, kind)(rows, m).numpy())
    np.testing.assert_array_equal(a.calls.numpy(), b.calls.numpy())
    np.testing.assert_array_equal(a.normal(None, 3).numpy(), b.normal(None, 3).numpy())
    with pytest.raises(ValueError, match="at most 4"):
        a.draws(rows, *[("normal", 2)] * 5)
    with pytest.raises(ValueError, match="'uniform' or 'normal'"):
        a.draws(rows, ("gauss", 2))
