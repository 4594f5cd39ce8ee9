"""CRC32C (FORMAT §7): the lane-parallel implementation against a bit-by-bit reference."""
import time

import numpy as np
import pytest

from checkerpose_weights.format.crc32c import CHECK_VALUE, crc32c, crc32c_bytewise


def test_check_value():
    assert CHECK_VALUE == 0xE3069283
    assert crc32c(b"123456789") == 0xE3069283
    assert crc32c_bytewise(b"123456789") == 0xE3069283
    assert crc32c(b"") == 0 and crc32c_bytewise(b"") == 0


def test_rfc3720_vectors():
    # iSCSI (RFC 3720 B.4) test patterns; the CRC bytes there are sent little-endian
    assert crc32c(bytes(32)) == 0x8A9136AA
    assert crc32c(b"\xff" * 32) == 0x62A8AB43
    assert crc32c(bytes(range(32))) == 0x46DD794E
    assert crc32c(bytes(range(31, -1, -1))) == 0x113FDB5C


@pytest.mark.parametrize("n", [1, 3, 15, 16, 17, 511, 512, 513, 1000, 4099, 65543, 300007])
def test_matches_bytewise(n):
    rng = np.random.default_rng(n)
    data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    assert crc32c(data) == crc32c_bytewise(data)


def test_input_types_and_chaining():
    rng = np.random.default_rng(7)
    arr = rng.standard_normal((37, 129)).astype(np.float32)
    raw = arr.tobytes()
    want = crc32c_bytewise(raw)
    assert crc32c(arr) == want
    assert crc32c(memoryview(raw)) == want
    assert crc32c(bytearray(raw)) == want
    assert crc32c(np.asfortranarray(arr)) == want  # numpy arrays are taken in C order
    for cut in (0, 1, 700, len(raw) - 1, len(raw)):
        assert crc32c(raw[cut:], crc32c(raw[:cut])) == want
    with pytest.raises(ValueError):
        crc32c(memoryview(raw)[::2])


def test_speed_90mb():
    n = 90 * 1000 * 1000
    data = (np.arange(n, dtype=np.uint32) * np.uint32(2654435761) >> np.uint32(13)).astype(np.uint8)
    best = float("inf")
    for _ in range(2):
        t = time.perf_counter()
        c = crc32c(data)
        best = min(best, time.perf_counter() - t)
        if best < 2.0:
            break
    # cross-check a slice against the reference, and the composition of the whole
    assert crc32c(data[:70001]) == crc32c_bytewise(data[:70001].tobytes())
    assert crc32c(data[n // 2:], crc32c(data[: n // 2])) == c
    assert best < 2.0, "CRC32C of 90 MB took %.2f s" % best
