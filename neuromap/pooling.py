r"""Andpool and Orpool: min- and max-pooling of binary images (paper Sec. III-A), and the
k-of-b² Andpool that tolerates holes.

For a binary image :math:`I\in\{0,1\}^{H\times W}` and block size b (non-overlapping blocks,
stride b, a ragged border of fewer than b rows/columns is dropped):

.. math::

    \mathrm{Andpool}_{b,k}(I)[i,j] = \Big[\sum_{u,v<b} I[bi+u,\,bj+v] \ge k\Big], \qquad
    \mathrm{Orpool}_b(I)[i,j] = \bigvee_{u,v<b} I[bi+u,\,bj+v]

for :math:`0 \le i < \lfloor H/b \rfloor`, :math:`0 \le j < \lfloor W/b \rfloor`, with
:math:`k = k(b, f) = \lceil f\,b^2 \rceil` (:func:`and_threshold`, the model's ``and_fraction`` f,
:math:`0 < f \le 1`). With f = 1, :math:`k = b^2` and the Andpool is the paper's AND,
:math:`\bigwedge_{u,v<b} I[bi+u,\,bj+v]`; with f < 1 a block is lit when at least k of its
:math:`b^2` pixels are (issue 10: a foot pad's sliding tread leaves a few pixels of a covered block
without an event in a frame, so the strict AND almost never lights on most robots). The lit set
only grows as f falls (k is non-decreasing in f). Both accept a single image (H, W) or a stack
(..., H, W) and return bool of shape (..., H//b, W//b).

How it is fast: a numba kernel folds the b rows of each block-row into one row with a bytewise
AND (OR; a bytewise sum for k < b²) that the compiler vectorises, then reduces each run of b bytes,
all blocks side by side. A block with at least k lit pixels has at least :math:`\lceil k/b\rceil`
non-empty rows, so when the first :math:`z = b - \lceil k/b \rceil + 1` rows of a block-row are all
zero no block of it can be lit and the rest is not read (z = 1 for the AND: binary DVS frames are
sparse, so most block-rows are settled by reading one or two rows). f = 1 runs the AND kernel
itself. :func:`andpool_numpy` / :func:`orpool_numpy` are the plain reshape-and-reduce versions
(same results). Lava's pool process models (:mod:`neuromap.lava_net.procs`) run the numpy forms
below (:func:`count_blocks`, :func:`pool_packed`, :func:`pool_rows_first`): the same results
(tested), without loading numba in Lava's processes.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["andpool", "orpool", "andpool_numpy", "orpool_numpy", "and_threshold", "check_fraction",
           "count_blocks", "pool_packed", "pool_rows_first"]

#: f * b^2 this close above an integer counts as that integer: a fraction written as k / b^2
#: (0.9 = 90/100) must give k, not k + 1, after floating-point rounding of the product.
_ROUNDING = 1e-9


def _check_block(b) -> int:
    if isinstance(b, (bool, np.bool_)) or int(b) != b or b < 1:
        raise ValueError(f"block size must be an integer >= 1, got {b!r}")
    return int(b)


def check_fraction(fraction) -> float:
    """The Andpool fraction f as a float, ValueError unless it is a number with 0 < f <= 1."""
    if isinstance(fraction, (bool, np.bool_)) or not isinstance(fraction, (int, float, np.integer, np.floating)):
        raise ValueError(f"Andpool fraction must be a number in (0, 1], got {fraction!r}")
    f = float(fraction)
    if not 0.0 < f <= 1.0:
        raise ValueError(f"Andpool fraction must be in (0, 1], got {fraction!r}")
    return f


def and_threshold(b: int, fraction: float = 1.0) -> int:
    r"""k, the number of lit pixels of a b x b block that light its Andpool output (the one place
    this is computed; every Andpool form uses it):

    .. math::

        k(b, f) = \minig(b^2,\ \max(1,\ \lceil f\,b^2 - \epsilon 
ceil)ig), \qquad 0 < f \le 1,

    with :math:`\epsilon = 10^{-9}` absorbing the rounding of :math:`f b^2` in floating point
    (so f = k/b² gives k). f = 1 gives :math:`k = b^2`, the paper's AND; k is non-decreasing in f,
    so the set of lit blocks only grows as f falls. Examples: b = 10, f = 0.9: k = 90; b = 2 or 3,
    f = 0.9: k = 4, 9 (the AND: one hole is already more than a tenth of the block)."""
    b = _check_block(b)
    f = check_fraction(fraction)
    n = b * b
    return int(min(n, max(1, math.ceil(f * n - _ROUNDING))))


def _blocks(img: np.ndarray, b: int) -> np.ndarray:
    b = _check_block(b)
    img = np.asarray(img, dtype=bool)
    H, W = img.shape[-2:]
    h, w = H // b, W // b
    v = img[..., : h * b, : w * b]
    return v.reshape(*img.shape[:-2], h, b, w, b)


def andpool_numpy(img: np.ndarray, b: int, fraction: float = 1.0) -> np.ndarray:
    """Andpool as a numpy reshape + ``all`` (f = 1) or a count ``>= k`` (the reference definition)."""
    return _andpool_ref(img, b, and_threshold(b, fraction))


def _andpool_ref(img, b: int, k: int) -> np.ndarray:
    blocks = _blocks(img, b)
    if k >= b * b:
        return blocks.all(axis=(-3, -1))
    return blocks.sum(axis=(-3, -1), dtype=np.int64) >= k


def orpool_numpy(img: np.ndarray, b: int) -> np.ndarray:
    """Orpool as a numpy reshape + ``any`` (the reference definition)."""
    return _blocks(img, b).any(axis=(-3, -1))


# ---------------------------------------------------------------- numpy forms (Lava's pool models)
def pool_packed(x, H: int, W: int, b: int, all_: bool = True) -> np.ndarray:
    """Andpool (``all_``) or Orpool of a packed binary image (``np.packbits`` of (H, W), W % 8 == 0):
    AND/OR the b image rows of each block row on the packed bytes (8 pixels per operation), unpack
    only those (H/b x W bits), then the b columns of each block as b strided ANDs/ORs. The pool
    models' fast path: measured ~3-4x faster than unpacking the whole image (600x600, b = 10:
    ~0.15 ms instead of ~0.5 ms per frame); the same result as :func:`andpool` and :func:`orpool` (tested)."""
    h, w = H // b, W // b
    op = np.bitwise_and if all_ else np.bitwise_or
    r = np.asarray(x, dtype=np.uint8)[: h * b * W // 8].reshape(h, b, W // 8)
    acc = op(r[:, 0], r[:, 1]) if b > 1 else r[:, 0].copy()
    for i in range(2, b):
        op(acc, r[:, i], out=acc)
    bits = np.unpackbits(acc, axis=1, count=W)[:, : w * b].reshape(h * w, b)
    out = bits[:, 0].copy()
    for i in range(1, b):
        op(out, bits[:, i], out=out)
    return out.astype(bool).reshape(h, w)


def count_blocks(img, b: int) -> np.ndarray:
    """Lit pixels per b x b block of a 0/1 uint8 image (H, W): the b rows of each block row added
    as whole rows, then the b columns of each block as b strided adds, in the narrowest unsigned
    type that holds b*b. The k-of-b*b pool models' path: measured ~0.06 ms per 600x600 frame
    (b = 10) against ~0.7 ms for one ``sum(axis=(1, 3))`` over the 4-D view (the same counts;
    tested against :func:`andpool_numpy`).

    Fast path (even b <= 14, W a multiple of b and of 8, a C-contiguous image; the 600x600 ROI
    with b = 10): the rows are added as ``uint64`` words, 8 pixels per add (each byte's sum is at
    most b, so no carry crosses a byte), and the columns as ``uint16`` pairs of pixels (each byte's
    sum at most b*b/2), whose two bytes are added last: the same counts, measured 0.033 ms instead
    of 0.053-0.062 ms per 600x600 frame (CPU time, b = 10, alone; inside a loaded Lava worker the
    difference was smaller)."""
    H, W = img.shape
    h, w = H // b, W // b
    if b % 2 == 0 and b * b <= 255 and W == w * b and W % 8 == 0 and img.dtype == np.uint8 \
            and img.flags.c_contiguous:
        rows = np.add.reduce(img[: h * b].reshape(h, b, W).view(np.uint64), axis=1)  # (h, W/8) words
        pairs = rows.view(np.uint16).reshape(h * w, b // 2)    # each uint16: two pixel columns' sums
        s = pairs[:, 0] + pairs[:, 1] if b > 2 else pairs[:, 0].copy()
        for i in range(2, b // 2):
            s += pairs[:, i]
        two = s.view(np.uint8).reshape(h * w, 2)
        return (two[:, 0] + two[:, 1]).reshape(h, w)
    dt = np.uint8 if b * b <= 255 else np.uint16 if b * b <= 65535 else np.uint32
    r = img[: h * b, : w * b].reshape(h, b, w * b)
    acc = r[:, 0].astype(dt)
    for i in range(1, b):
        acc += r[:, i]
    cols = acc.reshape(h * w, b)
    out = cols[:, 0].copy()
    for i in range(1, b):
        out += cols[:, i]
    return out.reshape(h, w)


def pool_rows_first(img, b: int, all_: bool = True) -> np.ndarray:
    """Andpool (``all_``, the AND) or Orpool of a 0/1 uint8 image (H, W) with numpy: the b rows of
    each block reduced first, then its b columns (~5x faster than ``all(axis=(1, 3))`` on 600x600;
    the pool models' path for an unpacked image)."""
    H, W = img.shape
    h, w = H // b, W // b
    red = np.logical_and.reduce if all_ else np.logical_or.reduce
    rows = red(img[: h * b, : w * b].reshape(h, b, w * b), axis=1)
    return red(rows.reshape(h, w, b), axis=2).astype(bool)


# ---------------------------------------------------------------- numba kernels
_KERNELS: list = []


def _kernels():
    """``(AND/OR kernel, count kernel)``, compiled (or loaded from numba's cache) on first use so
    that importing this module does not load numba; None without numba."""
    if not _KERNELS:
        try:
            import numba as _nb
        except ImportError:  # pragma: no cover
            _KERNELS.append(None)
            return None

        @_nb.njit(cache=True, nogil=True, boundscheck=False)
        def _pool_kernel(img, b, is_and, out):  # pragma: no cover - compiled
            """img (N, H, W) uint8 0/1, out (N, h, w) bool."""
            n_img, h, w = out.shape
            wb = w * b
            acc = np.empty(wb, dtype=np.uint8)   # the b rows of a block-row folded into one
            s = np.empty(w, dtype=np.uint8)      # one value per block
            for n in range(n_img):
                for i in range(h):
                    r0 = i * b
                    row = img[n, r0]
                    live = np.uint8(0)
                    for q in range(wb):
                        acc[q] = row[q]
                        live |= row[q]
                    if is_and and live == 0:     # first row all zero: every block of this row is 0
                        for j in range(w):
                            out[n, i, j] = False
                        continue
                    for u in range(1, b):
                        row = img[n, r0 + u]
                        if is_and:
                            for q in range(wb):
                                acc[q] &= row[q]
                        else:
                            for q in range(wb):
                                acc[q] |= row[q]
                    for j in range(w):
                        s[j] = acc[j * b]
                    for v in range(1, b):        # across blocks: independent lanes, no long chain
                        if is_and:
                            for j in range(w):
                                s[j] &= acc[j * b + v]
                        else:
                            for j in range(w):
                                s[j] |= acc[j * b + v]
                    for j in range(w):
                        out[n, i, j] = s[j] != 0


        @_nb.njit(cache=True, nogil=True, boundscheck=False)
        def _count_kernel(img, b, k, out):  # pragma: no cover - compiled
            """k-of-b² Andpool: img (N, H, W) uint8 0/1, out (N, h, w) bool; 1 <= k < b*b <= 65535."""
            n_img, h, w = out.shape
            wb = w * b
            z = b - (k + b - 1) // b + 1         # this many empty first rows settle a block-row (module doc)
            acc = np.empty(wb, dtype=np.uint8)   # per column: lit pixels among the b rows (<= b <= 255)
            s = np.empty(w, dtype=np.uint16)     # per block: lit pixels (<= b*b)
            for n in range(n_img):
                for i in range(h):
                    r0 = i * b
                    row = img[n, r0]
                    live = np.uint8(0)
                    for q in range(wb):
                        acc[q] = row[q]
                        live |= row[q]
                    u = 1
                    while u < z:
                        row = img[n, r0 + u]
                        for q in range(wb):
                            acc[q] += row[q]
                            live |= row[q]
                        u += 1
                    if live == 0:
                        for j in range(w):
                            out[n, i, j] = False
                        continue
                    while u < b:
                        row = img[n, r0 + u]
                        for q in range(wb):
                            acc[q] += row[q]
                        u += 1
                    for j in range(w):
                        s[j] = acc[j * b]
                    for v in range(1, b):
                        for j in range(w):
                            s[j] += acc[j * b + v]
                    for j in range(w):
                        out[n, i, j] = s[j] >= k

        _KERNELS.append((_pool_kernel, _count_kernel))
    return _KERNELS[0]


def _pool(img, b, is_and: bool, k: int | None = None) -> np.ndarray:
    """Pool ``img``; ``k`` (Andpool only): lit pixels needed, None = b*b (the AND)."""
    b = _check_block(b)
    img = np.asarray(img)
    if img.ndim < 2:
        raise ValueError(f"pooling needs an image (H, W) or a stack (..., H, W), got shape {img.shape}")
    count = is_and and k is not None and k < b * b
    kernels = _kernels()
    if kernels is None or (count and b > 255):  # pragma: no cover - no numba, or a block too large for uint8 sums
        return _andpool_ref(img, b, b * b if k is None else k) if is_and else orpool_numpy(img, b)
    lead = img.shape[:-2]
    H, W = img.shape[-2:]
    h, w = H // b, W // b
    out = np.empty((*lead, h, w), dtype=bool)
    if out.size == 0:
        return out
    if img.dtype != bool:
        img = img.astype(bool)
    img = np.ascontiguousarray(img).reshape(-1, H, W).view(np.uint8)
    if count:
        kernels[1](img, b, int(k), out.reshape(-1, h, w))
    else:
        kernels[0](img, b, is_and, out.reshape(-1, h, w))
    return out


def andpool(img: np.ndarray, b: int, fraction: float = 1.0) -> np.ndarray:
    """Andpool over b x b blocks: 1 iff at least k = :func:`and_threshold` (b, ``fraction``) pixels of
    the block are 1; ``fraction`` = 1 (k = b²): the paper's AND, every pixel of the block is 1."""
    return _pool(img, b, True, and_threshold(b, fraction))


def orpool(img: np.ndarray, b: int) -> np.ndarray:
    """Block-wise OR over b x b blocks: 1 iff any pixel of the block is 1."""
    return _pool(img, b, False)
