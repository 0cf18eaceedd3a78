"""Sensor noise: per-vehicle counter-based standard normals (Philox4x64-10 and the ziggurat).

Row ``k`` of vehicle ``i`` is a pure function of the vehicle's key and ``k``: the normals
``numpy.random.Generator(numpy.random.Philox(key, counter=[0, k, 0, 0])).standard_normal(3)``
would draw, computed in a numba kernel without building a generator. Philox4x64-10 (Salmon,
Moraes, Dror and Shaw, "Parallel random numbers: as easy as 1, 2, 3", SC 2011) is numpy's
``Philox`` bit generator; the ziggurat (Marsaglia and Tsang, "The ziggurat method for generating
random variables", J. Stat. Softw. 5, 2000) is numpy's normal algorithm, with tables rebuilt
here (they agree with numpy's to about 1e-10 relative). Nothing is drawn ahead beyond a block
of rows and nothing is kept per vehicle beyond its key, so the memory is flat in N, rows can be
drawn in any block size, and vehicle ``i`` sees the same noise whatever the batch or its
chunking.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

_M0 = np.uint64(0xD2E7470EE14C6C93)
_M1 = np.uint64(0xCA5A826395121157)
_W0 = np.uint64(0x9E3779B97F4A7C15)
_W1 = np.uint64(0xBB67AE8584CAA73B)
_S11 = np.uint64(11)
_ONE = np.uint64(1)
_TWO_M53 = 2.0**-53


@intrinsic
def _mulhi64(typingctx, a, b):
    """High 64-bit word of the 128-bit product of two uint64 (one ``mul`` instruction)."""
    sig = types.uint64(types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        i128 = ir.IntType(128)
        p = builder.mul(builder.zext(args[0], i128), builder.zext(args[1], i128))
        return builder.trunc(builder.lshr(p, ir.Constant(i128, 64)), ir.IntType(64))

    return sig, codegen


@numba.njit(inline="always")
def _mulhilo(a, b):
    """(high, low) 64-bit words of the 128-bit product a·b."""
    return _mulhi64(a, b), a * b


@numba.njit(inline="always")
def _philox4x64(c0, c1, c2, c3, k0, k1):
    """Philox4x64-10 of counter (c0, c1, c2, c3) under key (k0, k1)."""
    for r in range(10):
        if r > 0:
            k0 = k0 + _W0
            k1 = k1 + _W1
        hi0, lo0 = _mulhilo(_M0, c0)
        hi1, lo1 = _mulhilo(_M1, c2)
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
    return c0, c1, c2, c3


@numba.njit(cache=True, nogil=True)
def philox_blocks(keys, counter, out):
    """Raw Philox4x64-10 words: ``out[i] = block(keys[i], (counter, 0, 0, 0))`` (N, 4) uint64."""
    c = np.uint64(counter)
    z = np.uint64(0)
    for i in range(keys.shape[0]):
        a, b, cc, d = _philox4x64(c, z, z, z, keys[i, 0], keys[i, 1])
        out[i, 0] = a
        out[i, 1] = b
        out[i, 2] = cc
        out[i, 3] = d


def _ziggurat_tables(n=256, r=3.6541528853610088, v=0.00492867323399):
    """Marsaglia and Tsang's ziggurat for the normal density ("The ziggurat method for
    generating random variables", J. Stat. Softw. 5, 2000): 256 layers of area ``v``, base
    layer at ``r``, for 52-bit uniforms (the layout of numpy's ``standard_normal``)."""
    m1 = 2.0**52

    def f(x):
        return math.exp(-0.5 * x * x)

    ki = np.zeros(n, dtype=np.uint64)
    wi = np.zeros(n)
    fi = np.zeros(n)
    q = v / f(r)
    ki[0] = np.uint64(int(r / q * m1))
    wi[0] = q / m1
    wi[n - 1] = r / m1
    fi[0] = 1.0
    fi[n - 1] = f(r)
    dn = tn = r
    for i in range(n - 2, 0, -1):
        dn = math.sqrt(-2.0 * math.log(v / dn + f(dn)))
        ki[i + 1] = np.uint64(int(dn / tn * m1))
        tn = dn
        fi[i] = f(dn)
        wi[i] = dn / m1
    return ki, wi, fi


_KI, _WI, _FI = _ziggurat_tables()
_ZIG_R = 3.6541528853610088
_ZIG_INV_R = 1.0 / _ZIG_R
_MASK52 = np.uint64(0x000FFFFFFFFFFFFF)
_FF = np.uint64(0xFF)
_S8 = np.uint64(8)


@numba.njit(cache=True, error_model="numpy", nogil=True)
def normal_rows(keys, k0, out):
    """Rows ``k0 … k0 + B − 1`` of every vehicle's normals: ``out[i, j, :]`` (N, B, w).

    Row k of a vehicle with key K is what ``numpy.random.Generator(numpy.random.Philox(key=K,
    counter=[0, k, 0, 0])).standard_normal(w)`` draws: the ziggurat on the 64-bit words of the
    Philox blocks of counters (1, k, 0, 0), (2, k, 0, 0), …
    """
    n, nb, width = out.shape
    ki, wi, fi = _KI, _WI, _FI
    words = np.empty(4, dtype=np.uint64)
    zero = np.uint64(0)
    for i in range(n):
        key0, key1 = keys[i, 0], keys[i, 1]
        for j in range(nb):
            row = np.uint64(k0 + j)
            blk = np.uint64(0)
            pos = 4
            for c in range(width):
                while True:
                    if pos == 4:
                        blk += _ONE
                        w0, w1, w2, w3 = _philox4x64(blk, row, zero, zero, key0, key1)
                        words[0], words[1], words[2], words[3] = w0, w1, w2, w3
                        pos = 0
                    r = words[pos]
                    pos += 1
                    idx = np.int64(r & _FF)
                    r = r >> _S8
                    neg = (r & _ONE) == _ONE
                    rabs = (r >> _ONE) & _MASK52
                    x = np.float64(rabs) * wi[idx]
                    if neg:
                        x = -x
                    if rabs < ki[idx]:
                        break
                    if idx == 0:  # the tail beyond r
                        while True:
                            if pos == 4:
                                blk += _ONE
                                w0, w1, w2, w3 = _philox4x64(blk, row, zero, zero, key0, key1)
                                words[0], words[1], words[2], words[3] = w0, w1, w2, w3
                                pos = 0
                            u1 = np.float64(words[pos] >> _S11) * _TWO_M53
                            pos += 1
                            if pos == 4:
                                blk += _ONE
                                w0, w1, w2, w3 = _philox4x64(blk, row, zero, zero, key0, key1)
                                words[0], words[1], words[2], words[3] = w0, w1, w2, w3
                                pos = 0
                            u2 = np.float64(words[pos] >> _S11) * _TWO_M53
                            pos += 1
                            xx = -_ZIG_INV_R * math.log1p(-u1)
                            yy = -math.log1p(-u2)
                            if yy + yy > xx * xx:
                                break
                        x = -(_ZIG_R + xx) if ((rabs >> _S8) & _ONE) == _ONE else _ZIG_R + xx
                        break
                    # the wedge of layer idx
                    if pos == 4:
                        blk += _ONE
                        w0, w1, w2, w3 = _philox4x64(blk, row, zero, zero, key0, key1)
                        words[0], words[1], words[2], words[3] = w0, w1, w2, w3
                        pos = 0
                    u = np.float64(words[pos] >> _S11) * _TWO_M53
                    pos += 1
                    if (fi[idx - 1] - fi[idx]) * u + fi[idx] < math.exp(-0.5 * x * x):
                        break
                out[i, j, c] = x


def keys_from_seeds(seeds) -> np.ndarray:
    """(N, 2) uint64 Philox keys, one from each SeedSequence's ``generate_state``."""
    keys = np.empty((len(seeds), 2), dtype=np.uint64)
    for i, s in enumerate(seeds):
        keys[i] = s.generate_state(2, np.uint64)
    return keys


class NoiseStream:
    """Rows of per-vehicle standard normals, drawn a block of rows at a time.

    Parameters
    ----------
    keys : (N, 2) uint64 array
        One Philox key per vehicle (:func:`keys_from_seeds`).
    width : int
        Normals per row (≤ 4).
    max_floats : int
        Size of the block buffer in floats (its rows: ``max(1, max_floats // (N width))``,
        at most 1024), so the memory does not grow with N.
    """

    def __init__(self, keys, width=3, max_floats=1 << 18):
        self.keys = np.ascontiguousarray(keys, dtype=np.uint64)
        n = self.keys.shape[0]
        self.width = int(width)
        self.block = int(max(1, min(1024, max_floats // max(1, n * self.width))))
        # time-major, so that each (N, width) row handed out is contiguous; the kernel fills
        # it through its (N, block, width) view
        self._rows = np.empty((self.block, n, self.width))
        self.buf = self._rows.transpose(1, 0, 2)
        self.start = -self.block  # row index of buf[:, 0] (before the first fill)
        self.k = self.block  # next row within buf

    def take(self, m: int) -> list:
        """The next ``m`` (≤ block) rows, each (N, width): views valid together until the
        next call (a refill starts at the first row not yet handed out)."""
        block = self.take_block(m)
        return [block[j] for j in range(m)]

    def take_block(self, m: int) -> np.ndarray:
        """The next ``m`` (≤ block) rows as one (m, N, width) array: the rows :meth:`take`
        would hand out, refilled by the same rule (a view valid until the next call)."""
        if self.k + m > self.block:
            self.start += self.k
            normal_rows(self.keys, self.start, self.buf)
            self.k = 0
        rows = self._rows[self.k : self.k + m]
        self.k += m
        return rows
