"""NIR's linear nodes as matrices: ``Affine``, ``Linear``, ``Flatten``, ``SumPool2d``, ``Conv2d``.

:func:`linear_node` gives a node's matrix (n_out, n_in) on C-order flattened vectors, its bias
(n_out,) or None, and its output shape; :mod:`neuromap.nir.import_` composes chains of them into
projections. ``Conv2d`` is a cross-correlation as in PyTorch (``weight`` (C_out, C_in/groups, kH,
kW), stride, padding (ints or ``'valid'``/``'same'``), dilation, groups); ``SumPool2d`` is a
per-channel convolution with ones; ``Flatten`` is the identity on flattened data.
"""
from __future__ import annotations

import numpy as np

from neuromap.errors import UserError

MAX_DENSE = 25_000_000  # weights per composed projection (dense float64: 200 MB)


def pair(x, name, node) -> tuple:
    a = np.asarray(x).reshape(-1)
    if a.size == 1:
        a = np.repeat(a, 2)
    if a.size != 2:
        raise UserError(f"node {node!r}: {name} must be one or two integers, got {x!r}")
    return int(a[0]), int(a[1])


def shape_of(x) -> tuple:
    return tuple(int(v) for v in np.asarray(x).reshape(-1))


def conv_matrix(in_shape, weight, stride, padding, dilation, groups, name):
    """Dense matrix (C_out*H_out*W_out, C*H*W) of a 2-d convolution (cross-correlation, as torch)."""
    import scipy.sparse as sp

    if len(in_shape) == 2:
        in_shape = (1,) + tuple(in_shape)
    if len(in_shape) != 3:
        raise UserError(f"node {name!r}: Conv2d/SumPool2d needs a (C, H, W) input, got {in_shape}")
    C, H, W = in_shape
    w = np.asarray(weight, dtype=np.float64)
    if w.ndim != 4:
        raise UserError(f"node {name!r}: weight must be (C_out, C_in/groups, kH, kW), got {w.shape}")
    Co, Cg, kh, kw = w.shape
    if groups < 1 or C % groups or Co % groups or Cg != C // groups:
        raise UserError(f"node {name!r}: groups {groups} do not fit {C} input and {Co} output channels")
    sh, sw = stride
    dh, dw = dilation
    if isinstance(padding, str):
        if padding == "valid":
            ph = pw = 0
        else:  # "same" (stride 1)
            ph, pw = (dh * (kh - 1)) // 2, (dw * (kw - 1)) // 2
    else:
        ph, pw = padding
    Ho = (H + 2 * ph - dh * (kh - 1) - 1) // sh + 1
    Wo = (W + 2 * pw - dw * (kw - 1) - 1) // sw + 1
    if Ho < 1 or Wo < 1:
        raise UserError(f"node {name!r}: output would be empty for input {in_shape}")
    if Co * Ho * Wo * C * H * W > MAX_DENSE * 64:
        raise UserError(f"node {name!r}: convolution of {in_shape} too large for neuromap's dense projections")
    rows, cols, vals = [], [], []
    oy, ox = np.meshgrid(np.arange(Ho), np.arange(Wo), indexing="ij")
    oy, ox = oy.reshape(-1), ox.reshape(-1)
    for co in range(Co):
        g = co // (Co // groups)
        for ci in range(Cg):
            c = g * Cg + ci
            for a in range(kh):
                for b in range(kw):
                    if w[co, ci, a, b] == 0:
                        continue
                    iy = oy * sh - ph + a * dh
                    ix = ox * sw - pw + b * dw
                    ok = (iy >= 0) & (iy < H) & (ix >= 0) & (ix < W)
                    rows.append(co * Ho * Wo + (oy * Wo + ox)[ok])
                    cols.append(c * H * W + (iy * W + ix)[ok])
                    vals.append(np.full(int(ok.sum()), w[co, ci, a, b]))
    n_out, n_in = Co * Ho * Wo, C * H * W
    if rows:
        m = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_out, n_in))
        m = m.tocsr()
    else:
        m = sp.csr_matrix((n_out, n_in))
    return m, (Co, Ho, Wo)


def linear_node(node, name, in_shape):
    """(matrix (n_out, n_in) sparse or dense, bias (n_out,) or None, out_shape) of a linear node."""
    import scipy.sparse as sp

    t = type(node).__name__
    n_in = int(np.prod(in_shape))
    if t in ("Affine", "Linear"):
        w = np.asarray(node.weight, dtype=np.float64)
        if w.ndim != 2:
            raise UserError(f"node {name!r}: {t} weight must be 2-d (out, in), got {w.shape}")
        if w.shape[1] != n_in:
            raise UserError(f"node {name!r}: {t} expects {w.shape[1]} inputs, gets {n_in} (shape {in_shape})")
        b = None
        if t == "Affine":
            b = np.broadcast_to(np.asarray(node.bias, dtype=np.float64), (w.shape[0],)).copy()
        return w, b, (w.shape[0],)
    if t == "Flatten":
        return sp.identity(n_in, format="csr"), None, (n_in,)
    if t == "SumPool2d":
        kh, kw = pair(node.kernel_size, "kernel_size", name)
        C = in_shape[0] if len(in_shape) == 3 else 1
        w = np.zeros((C, 1, kh, kw))
        w[:, 0] = 1.0
        m, out = conv_matrix(in_shape, w, pair(node.stride, "stride", name), pair(node.padding, "padding", name),
                              (1, 1), C, name)
        return m, None, out
    if t == "Conv2d":
        pad = node.padding
        if isinstance(pad, (bytes, np.bytes_)):
            pad = pad.decode()
        if not isinstance(pad, str):
            pad = pair(pad, "padding", name)
        m, out = conv_matrix(in_shape, node.weight, pair(node.stride, "stride", name), pad,
                              pair(node.dilation, "dilation", name), int(np.asarray(node.groups).reshape(-1)[0]), name)
        b = np.asarray(node.bias, dtype=np.float64).reshape(-1)
        bias = None
        if b.size and np.any(b != 0):
            if b.size != out[0]:
                raise UserError(f"node {name!r}: bias has {b.size} values for {out[0]} channels")
            bias = np.repeat(b, out[1] * out[2])
        return m, bias, out
    raise AssertionError(t)
