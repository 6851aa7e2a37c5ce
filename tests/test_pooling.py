"""neuromap.pooling: Andpool/Orpool equal their definition, written out block by block."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import neuromap.pooling as pooling
from neuromap.pooling import andpool, andpool_numpy, orpool, orpool_numpy

SETTINGS = dict(deadline=None, max_examples=80, suppress_health_check=[HealthCheck.too_slow])


def brute(img, b, op):
    """Andpool/Orpool by the definition: the AND of a block's b*b pixels is "all b*b lit", the OR
    "at least one lit" (brute_count, below)."""
    return brute_count(img, b, b * b if op == "and" else 1)


@st.composite
def images(draw):
    lead = draw(st.sampled_from([(), (1,), (3,), (2, 2)]))
    H, W = draw(st.integers(0, 33)), draw(st.integers(0, 33))
    b = draw(st.integers(1, 12))
    density = draw(st.sampled_from([0.0, 0.3, 0.8, 0.97, 1.0]))
    seed = draw(st.integers(0, 2**32 - 1))
    img = np.random.default_rng(seed).random(lead + (H, W)) < density
    if draw(st.booleans()):  # whole blocks of ones, so Andpool has something to find
        for _ in range(draw(st.integers(0, 4))):
            if H >= b and W >= b:
                i, j = draw(st.integers(0, H // b - 1)), draw(st.integers(0, W // b - 1))
                img[..., i * b:(i + 1) * b, j * b:(j + 1) * b] = True
    return img, b


@settings(**SETTINGS)
@given(images())
def test_andpool_orpool_match_definition(case):
    img, b = case
    for op, fast, ref in (("and", andpool, andpool_numpy), ("or", orpool, orpool_numpy)):
        want = brute(img, b, op)
        got = fast(img, b)
        assert got.dtype == bool and got.shape == want.shape == img.shape[:-2] + (img.shape[-2] // b, img.shape[-1] // b)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(ref(img, b), want)


@settings(**dict(SETTINGS, max_examples=40))
@given(hnp.arrays(np.uint8, hnp.array_shapes(min_dims=2, max_dims=3, max_side=24), elements=st.integers(0, 3)),
       st.integers(1, 6))
def test_integer_and_strided_input(img, b):
    # nonzero counts as lit; a non-contiguous view gives the same result as its copy
    for op, fast in (("and", andpool), ("or", orpool)):
        np.testing.assert_array_equal(fast(img, b), brute(img != 0, b, op))
        view = img[..., ::-1, ::2]
        np.testing.assert_array_equal(fast(view, b), brute(np.ascontiguousarray(view) != 0, b, op))


def test_b1_is_identity_and_ragged_border_dropped():
    img = np.random.default_rng(0).random((4, 7, 9)) < 0.5
    np.testing.assert_array_equal(andpool(img, 1), img)
    np.testing.assert_array_equal(orpool(img, 1), img)
    full = np.ones((23, 21), dtype=bool)
    full[20:, :] = False          # the ragged rows 20..22 are outside every 10x10 block
    full[:, 20] = False
    np.testing.assert_array_equal(andpool(full, 10), np.ones((2, 2), bool))
    one = np.zeros((600, 600), bool)
    one[317, 42] = True
    o = orpool(one, 10)
    assert o.sum() == 1 and o[31, 4] and not andpool(one, 10).any()


def test_paper_sizes():
    frames = np.zeros((5, 600, 600), bool)
    frames[2, 100:110, 250:260] = True     # one full block
    frames[3, 100:110, 250:259] = True     # one pixel short of a block
    i10 = andpool(frames, 10)
    assert i10.shape == (5, 60, 60)
    assert i10.sum() == 1 and i10[2, 10, 25]


@pytest.mark.parametrize("b", [0, -3, 2.5, True])
def test_bad_block(b):
    with pytest.raises(ValueError):
        andpool(np.ones((4, 4), bool), b)
    with pytest.raises(ValueError):
        orpool(np.ones((4, 4), bool), b)


def test_bad_shape():
    with pytest.raises(ValueError):
        andpool(np.ones(5, bool), 2)


def test_numpy_fallback(monkeypatch):
    img = np.random.default_rng(1).random((3, 25, 31)) < 0.9
    with monkeypatch.context() as mp:
        mp.setattr(pooling, "_kernels", lambda: None)
        a, o = andpool(img, 4), orpool(img, 4)
    np.testing.assert_array_equal(a, brute(img, 4, "and"))
    np.testing.assert_array_equal(o, brute(img, 4, "or"))


# ---- the k-of-b^2 Andpool (and_fraction < 1, issue 10) ---------------------------------------

def brute_count(img, b, k):
    """The k-of-b^2 Andpool by the definition: block (i, j) is lit iff >= k of its b*b pixels are."""
    img = np.asarray(img, dtype=bool)
    lead, (H, W) = img.shape[:-2], img.shape[-2:]
    h, w = H // b, W // b
    out = np.zeros(lead + (h, w), dtype=bool)
    for idx in np.ndindex(*lead):
        for i in range(h):
            for j in range(w):
                out[idx + (i, j)] = sum(bool(img[idx + (b * i + u, b * j + v)]) for u in range(b) for v in range(b)) >= k
    return out


fractions = st.one_of(st.sampled_from([1.0, 0.9, 0.5, 0.01, 0.99]), st.floats(1e-6, 1.0))


@settings(**SETTINGS)
@given(images(), fractions)
def test_k_of_b2_andpool_matches_definition(case, f):
    img, b = case
    k = pooling.and_threshold(b, f)
    assert 1 <= k <= b * b and k >= f * b * b - 1e-6 and (k == 1 or k - 1 < f * b * b)
    want = brute_count(img, b, k)
    np.testing.assert_array_equal(andpool(img, b, f), want)
    np.testing.assert_array_equal(andpool_numpy(img, b, f), want)


@settings(**SETTINGS)
@given(images())
def test_fraction_one_is_the_strict_and(case):
    img, b = case
    assert pooling.and_threshold(b, 1.0) == b * b
    want = brute(img, b, "and")
    np.testing.assert_array_equal(andpool(img, b, 1.0), want)
    np.testing.assert_array_equal(andpool(img, b), want)
    np.testing.assert_array_equal(andpool_numpy(img, b, 1.0), want)


@settings(**SETTINGS)
@given(images(), fractions, fractions)
def test_lit_set_is_monotone_in_the_fraction(case, f1, f2):
    img, b = case
    lo, hi = min(f1, f2), max(f1, f2)
    assert pooling.and_threshold(b, lo) <= pooling.and_threshold(b, hi)
    a_lo, a_hi = andpool(img, b, lo), andpool(img, b, hi)
    assert not (a_hi & ~a_lo).any()          # lit at the larger fraction => lit at the smaller


def test_and_threshold_values():
    assert pooling.and_threshold(10, 0.9) == 90 and pooling.and_threshold(10, 1.0) == 100
    assert pooling.and_threshold(10, 0.905) == 91 and pooling.and_threshold(10, 0.895) == 90
    assert pooling.and_threshold(2, 0.9) == 4 and pooling.and_threshold(3, 0.9) == 9   # small blocks: the AND
    assert pooling.and_threshold(4, 0.9) == 15 and pooling.and_threshold(10, 1e-12) == 1
    for b in range(1, 17):                   # k / b^2 gives k back despite float rounding
        for k in range(1, b * b + 1):
            assert pooling.and_threshold(b, k / (b * b)) == k


@pytest.mark.parametrize("f", [0.0, -0.1, 1.0000001, 2, float("nan"), float("inf"), True, "0.9", None])
def test_bad_fraction(f):
    with pytest.raises(ValueError, match="fraction"):
        andpool(np.ones((4, 4), bool), 2, f)
    with pytest.raises(ValueError, match="fraction"):
        pooling.and_threshold(2, f)


def test_k_of_b2_skips_nothing_it_should_count():
    # the kernel settles a block-row once its first z = b - ceil(k/b) + 1 rows are empty: a block
    # whose first z - 1 rows are empty and the other ceil(k/b) full has >= k lit pixels (lit), one
    # whose first z rows are empty has fewer than k (not lit, skipped)
    b = 10
    for k in (90, 81, 50, 11, 10, 9, 1):
        z = b - -(-k // b) + 1
        img = np.zeros((2 * b, b), bool)
        img[z - 1:b] = True                    # block-row 0: rows z-1 .. b-1 full
        img[b + z:] = True                     # block-row 1: rows z .. b-1 full
        got = andpool(img, b, k / (b * b))
        np.testing.assert_array_equal(got, brute_count(img, b, k))
        assert got[0, 0] and not got[1, 0]


def test_k_of_b2_numpy_fallback_and_paper_sizes(monkeypatch):
    rng = np.random.default_rng(3)
    img = rng.random((3, 25, 31)) < 0.9
    with monkeypatch.context() as mp:
        mp.setattr(pooling, "_kernels", lambda: None)
        a = andpool(img, 4, 0.8)
    np.testing.assert_array_equal(a, brute_count(img, 4, 13))
    frames = np.zeros((4, 600, 600), bool)
    frames[1, 100:110, 250:260] = True
    frames[1, 100, 250:260] = False           # 90 of 100: lit at 0.9, not by the AND
    frames[2, 100:110, 250:260] = True
    frames[2, 100:102, 250:260] = False       # 80: lit at neither
    frames[2, 100, 250] = True                # 81
    i10 = andpool(frames, 10, 0.9)
    assert i10.shape == (4, 60, 60) and i10.sum() == 1 and i10[1, 10, 25]
    assert not andpool(frames, 10).any()


@settings(**SETTINGS)
@given(images())
def test_rows_first_numpy_form_matches_definition(case):
    """:func:`neuromap.pooling.pool_rows_first` (Lava's pool models, unpacked images) is the
    Andpool / Orpool of the definition, ragged borders included."""
    img, b = case
    for one in img.reshape((int(np.prod(img.shape[:-2])),) + img.shape[-2:]):
        u8 = one.view(np.uint8)
        np.testing.assert_array_equal(pooling.pool_rows_first(u8, b, True), brute(one, b, "and"))
        np.testing.assert_array_equal(pooling.pool_rows_first(u8, b, False), brute(one, b, "or"))
