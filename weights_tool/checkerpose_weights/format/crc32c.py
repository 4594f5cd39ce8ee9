"""CRC32C (Castagnoli), as FORMAT.md §7 defines it.

Polynomial 0x1EDC6F41 in reflected form 0x82F63B78, initial register 0xFFFFFFFF, final XOR
0xFFFFFFFF; check value crc32c(b"123456789") == 0xE3069283.

`crc32c(data, value=0)` follows the zlib.crc32 convention: pass the previous result as `value`
to continue a running checksum, so crc32c(a + b) == crc32c(b, crc32c(a)).

Speed: the pure-Python byte loop does roughly 10 MB/s, far too slow for a 90 MB weight file.
Large inputs are therefore split into L equal chunks ("lanes") of m = 2^p bytes. numpy runs the
table-driven CRC on all lanes at once (slicing-by-4: one 32-bit word per lane per step), each
lane starting from a zero register. The CRC register update is affine over GF(2):

    R(r, A || B) = Z_|B|( R(r, A) ) XOR R(0, B)

where Z_n ("append n zero bytes") is a linear map on 32-bit values. Since every lane has a
power-of-two length, the lanes are merged by a balanced tree whose level k applies Z_(m·2^k);
each Z_(2^j) is cached as four 256-entry tables (one per input byte), so applying it to a
numpy vector is four gathers and three XORs. The bytes left after the lanes (fewer than m)
are processed by the same function recursively. `crc32c_bytewise` is the plain reference.
"""

import functools

import numpy as np

__all__ = ["crc32c", "crc32c_bytewise", "CHECK_VALUE", "POLY_REFLECTED"]

POLY_REFLECTED = 0x82F63B78
CHECK_VALUE = 0xE3069283
_MASK = 0xFFFFFFFF


def _make_byte_table():
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ POLY_REFLECTED if c & 1 else c >> 1
        table.append(c)
    return table


_T0 = _make_byte_table()  # Python ints, for the scalar loop


def _make_slice_tables():
    tabs = [list(_T0)]
    for _ in range(3):
        prev = tabs[-1]
        tabs.append([(v >> 8) ^ _T0[v & 0xFF] for v in prev])
    return [np.array(t, dtype=np.uint32) for t in tabs]


_S0, _S1, _S2, _S3 = _make_slice_tables()

# Inputs shorter than this use the scalar loop; the lane code needs at least a few lanes of
# 16 bytes to be worth its fixed cost.
_SCALAR_LIMIT = 512
_MAX_LANES = 16384


def _raw_scalar(r, data):
    t = _T0
    for b in data:
        r = t[(r ^ b) & 0xFF] ^ (r >> 8)
    return r


# ---- the zero-byte shift operators Z_(2^j) ----------------------------------------------
# An operator is a list of 32 ints: the images of the basis vectors 1<<i.

def _op_apply(op, x):
    r = 0
    i = 0
    while x:
        if x & 1:
            r ^= op[i]
        x >>= 1
        i += 1
    return r


def _op_square(op):
    return [_op_apply(op, v) for v in op]


@functools.lru_cache(maxsize=None)
def _zero_op_pow2(j):
    """Z_(2^j): the effect on the register of appending 2^j zero bytes."""
    if j == 0:
        return tuple(_T0[(1 << i) & 0xFF] ^ ((1 << i) >> 8) for i in range(32))
    return tuple(_op_square(_zero_op_pow2(j - 1)))


@functools.lru_cache(maxsize=None)
def _zero_tables_pow2(j):
    """Z_(2^j) as four 256-entry uint32 tables, one per register byte."""
    op = _zero_op_pow2(j)
    idx = np.arange(256, dtype=np.uint32)
    tabs = []
    for k in range(4):
        t = np.zeros(256, dtype=np.uint32)
        for b in range(8):
            t[(idx >> b) & 1 == 1] ^= np.uint32(op[8 * k + b])
        tabs.append(t)
    return tuple(tabs)


def _shift_scalar(r, n):
    """Z_n(r) for one register value and any n >= 0."""
    j = 0
    while n:
        if n & 1:
            r = _op_apply(_zero_op_pow2(j), r)
        n >>= 1
        j += 1
    return r


def _shift_vec(v, j):
    t0, t1, t2, t3 = _zero_tables_pow2(j)
    return t0[v & 0xFF] ^ t1[(v >> 8) & 0xFF] ^ t2[(v >> 16) & 0xFF] ^ t3[v >> 24]


# ---- lane-parallel core -----------------------------------------------------------------

def _raw(r, buf):
    """Register after feeding the bytes of the uint8 array `buf` into register r."""
    n = buf.shape[0]
    if n < _SCALAR_LIMIT:
        return _raw_scalar(r, buf.tobytes())
    # chunk length m = 2^p (≥ 16) so that there are at most _MAX_LANES lanes
    p = 4
    while (n >> p) > _MAX_LANES:
        p += 1
    m = 1 << p
    lanes = n >> p
    body = n - (n & (m - 1))
    words = buf[:body].view("<u4").reshape(lanes, m // 4)
    cols = np.ascontiguousarray(words.T)  # (m/4, lanes): one row per step
    s = np.zeros(lanes, dtype=np.uint32)
    x = np.empty(lanes, dtype=np.uint32)
    tmp = np.empty(lanes, dtype=np.uint32)
    for row in cols:
        np.bitwise_xor(s, row, out=x)
        np.take(_S3, x & 0xFF, out=s)
        np.right_shift(x, 8, out=tmp)
        tmp &= 0xFF
        s ^= np.take(_S2, tmp)
        np.right_shift(x, 16, out=tmp)
        tmp &= 0xFF
        s ^= np.take(_S1, tmp)
        np.right_shift(x, 24, out=tmp)
        s ^= np.take(_S0, tmp)
    # merge the lanes: pad with zero lanes at the front up to a power of two (a zero lane
    # contributes nothing), then combine pairs (a, b) -> Z_len(b)(a) ^ b level by level.
    width = 1
    while width < lanes:
        width <<= 1
    if width != lanes:
        s = np.concatenate([np.zeros(width - lanes, dtype=np.uint32), s])
    j = p
    while s.shape[0] > 1:
        s = _shift_vec(s[0::2], j) ^ s[1::2]
        j += 1
    r = _shift_scalar(r, body) ^ int(s[0])
    if body < n:
        r = _raw(r, buf[body:])
    return r


def _as_u8(data):
    if isinstance(data, np.ndarray):
        if not data.flags.c_contiguous:
            data = np.ascontiguousarray(data)
        return data.reshape(-1).view(np.uint8)
    mv = memoryview(data)
    if not mv.c_contiguous:
        raise ValueError("crc32c: buffer must be contiguous")
    return np.frombuffer(mv.cast("B"), dtype=np.uint8)


def crc32c(data, value=0):
    """CRC32C of `data` (bytes-like or numpy array), continuing from a previous `value`."""
    buf = _as_u8(data)
    r = (value ^ _MASK) & _MASK
    r = _raw(r, buf)
    return r ^ _MASK


def crc32c_bytewise(data, value=0):
    """Reference implementation: one byte at a time, bit by bit (slow; for tests)."""
    r = (value ^ _MASK) & _MASK
    for b in bytes(memoryview(data).cast("B")):
        r ^= b
        for _ in range(8):
            r = (r >> 1) ^ POLY_REFLECTED if r & 1 else r >> 1
    return r ^ _MASK
