"""PCD binary_compressed through python-lzf: the liblzf format as specified, and a real frame."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.lidar.pcd import _lzf_decompress, read_pcd, write_pcd


def test_lzf_literal_run_and_overlapping_back_reference():
    # liblzf lzf_d.c: ctrl < 32 is a literal run of ctrl+1 bytes; else length (ctrl >> 5) + 2,
    # offset ((ctrl & 31) << 8 | next byte) + 1 back, copied byte by byte (may overlap)
    assert _lzf_decompress(b"\x02abc\x80\x02", 9) == b"abcabcabc"
    with pytest.raises(ValueError):
        _lzf_decompress(b"\x02abc\x80\x02", 10)  # the header's raw size must be met exactly


def test_real_frame_compressed_round_trip(lidar_dir, tmp_path):
    c = read_pcd(lidar_dir / "2.pcd")
    p = tmp_path / "c.pcd"
    write_pcd(p, c.xyz_m, c.intensity, data="binary_compressed")
    raw = (lidar_dir / "2.pcd").stat().st_size
    assert p.stat().st_size < 0.9 * c.n * 16 < raw  # really compressed, not literal runs
    back = read_pcd(p)
    np.testing.assert_array_equal(back.xyz_m, c.xyz_m.astype(np.float32))
    np.testing.assert_array_equal(back.intensity, c.intensity)
    data = bytearray(p.read_bytes())
    data[-200:-190] = b"\xff" * 10
    p.write_bytes(bytes(data))
    with pytest.raises(InputError, match="corrupt LZF data"):
        read_pcd(p)
