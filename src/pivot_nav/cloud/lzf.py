"""LZF (liblzf) compression as used by PCD ``binary_compressed``, in numba.

The decompressor reads any valid liblzf stream (e.g. files written by PCL). The compressor is
a small greedy LZF encoder (3-byte hash, one candidate per slot): valid liblzf output, a little
larger than liblzf's own.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from pivot_nav.errors import CloudError

__all__ = ["lzf_compress", "lzf_decompress"]

_MAX_OFF = 1 << 13
_MAX_REF = (1 << 8) + (1 << 3)  # longest back-reference: 264 bytes
_HLOG = 16


@njit(cache=True)
def _decompress(src: NDArray[np.uint8], dst: NDArray[np.uint8]) -> int:  # pragma: no cover - numba
    ip = 0
    op = 0
    n_in = src.shape[0]
    n_out = dst.shape[0]
    while ip < n_in:
        ctrl = int(src[ip])
        ip += 1
        if ctrl < 32:
            length = ctrl + 1
            if op + length > n_out:
                return -1
            if ip + length > n_in:
                return -2
            for k in range(length):
                dst[op + k] = src[ip + k]
            ip += length
            op += length
        else:
            length = ctrl >> 5
            ref = op - ((ctrl & 0x1F) << 8) - 1
            if length == 7:
                if ip >= n_in:
                    return -2
                length += int(src[ip])
                ip += 1
            if ip >= n_in:
                return -2
            ref -= int(src[ip])
            ip += 1
            length += 2
            if op + length > n_out:
                return -1
            if ref < 0:
                return -3
            for k in range(length):
                dst[op + k] = dst[ref + k]
            op += length
    return op


@njit(cache=True)
def _compress(src: NDArray[np.uint8], dst: NDArray[np.uint8]) -> int:  # pragma: no cover - numba
    n = src.shape[0]
    table = np.full(1 << _HLOG, -1, dtype=np.int64)
    ip = 0
    op = 0
    lit_start = 0  # start of the pending literal run
    while ip < n:
        best = 0
        ref = -1
        if ip + 2 < n:
            h = ((int(src[ip]) << 16) | (int(src[ip + 1]) << 8) | int(src[ip + 2])) * 2654435761
            h = (h >> 8) & ((1 << _HLOG) - 1)
            cand = table[h]
            table[h] = ip
            if cand >= 0 and ip - cand <= _MAX_OFF:
                limit = min(_MAX_REF, n - ip)
                m = 0
                while m < limit and src[cand + m] == src[ip + m]:
                    m += 1
                if m >= 3:
                    best = m
                    ref = cand
        if best == 0:
            ip += 1
            if ip - lit_start == 32:
                dst[op] = 31
                op += 1
                for k in range(32):
                    dst[op + k] = src[lit_start + k]
                op += 32
                lit_start = ip
            continue
        run = ip - lit_start
        if run > 0:
            dst[op] = run - 1
            op += 1
            for k in range(run):
                dst[op + k] = src[lit_start + k]
            op += run
        off = ip - ref - 1
        length = best - 2
        if length < 7:
            dst[op] = (length << 5) | (off >> 8)
            op += 1
        else:
            dst[op] = (7 << 5) | (off >> 8)
            dst[op + 1] = length - 7
            op += 2
        dst[op] = off & 0xFF
        op += 1
        ip += best
        lit_start = ip
    run = ip - lit_start
    if run > 0:
        dst[op] = run - 1
        op += 1
        for k in range(run):
            dst[op + k] = src[lit_start + k]
        op += run
    return op


def lzf_decompress(data: bytes | NDArray[np.uint8], size: int, *, source: str = "LZF data") -> bytes:
    """Decompress an LZF stream that must expand to exactly ``size`` bytes.

    Raises:
        CloudError: the stream is corrupt, truncated, or expands to another size.
    """
    src = np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes | bytearray) else data
    dst = np.empty(int(size), dtype=np.uint8)
    got = int(_decompress(np.ascontiguousarray(src), dst)) if src.size else 0
    problems = {
        -1: "expands past the declared size",
        -2: "ends mid-instruction",
        -3: "refers before the start",
    }
    if got < 0:
        raise CloudError(f"{source}: LZF stream is corrupt ({problems[got]})")
    if got != size:
        raise CloudError(f"{source}: LZF stream expands to {got} bytes, header says {size}")
    return dst.tobytes()


def lzf_compress(data: bytes | NDArray[np.uint8]) -> bytes:
    """Compress bytes to a liblzf stream (never longer than ``len + len // 32 + 1``)."""
    src = np.ascontiguousarray(np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes) else data)
    dst = np.empty(src.size + src.size // 32 + 16, dtype=np.uint8)
    n = int(_compress(src, dst)) if src.size else 0
    return dst[:n].tobytes()
