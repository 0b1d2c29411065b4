"""Transparent reading of compressed RINEX files.

Archives distribute RINEX gzip'ed (``.gz``), Unix-compressed (``.Z``),
bzip2'ed (``.bz2``), zipped, and observation files additionally in
Hatanaka's Compact RINEX (``.crx``, ``.YYd``), usually both (``.crx.gz``).
:func:`read_rinex_text` detects each layer from the file's first bytes, not
its name (renamed files are common), and returns the plain RINEX text.

gzip, bzip2 and zip go through the standard library; ``.Z`` (LZW) through
``ncompress`` and Compact RINEX through the maintained ``hatanaka`` package
(Hatanaka's own C ``crx2rnx``), both imported only when such a file is read,
so that reading a plain file costs nothing extra.

A corrupt or truncated stream is an :class:`~fgnlos.errors.InputError`
naming the file and the layer, never a half-read file.
"""

from __future__ import annotations

from pathlib import Path

from fgnlos.errors import InputError

_GZIP = b"\x1f\x8b"
_LZW = b"\x1f\x9d"
_BZ2 = b"BZh"
_ZIP = b"PK\x03\x04"
_CRINEX = b"CRINEX VERS"  # first line label of Compact RINEX 1.0 and 3.0 ('CRINEX VERS   / TYPE')

# At most this many layers (e.g. zip of gzip of crx); a file that keeps unwrapping is rejected.
_MAX_LAYERS = 4


def compression_layers(data: bytes) -> str | None:
    """Name of the outermost compression layer of ``data`` ('gzip', 'Z', 'bz2', 'zip', 'hatanaka') or None."""
    if data.startswith(_GZIP):
        return "gzip"
    if data.startswith(_LZW):
        return "Z"
    if data.startswith(_BZ2):
        return "bz2"
    if data.startswith(_ZIP):
        return "zip"
    if _CRINEX in data[:80] and b"CRINEX VERS   / TYPE" in data[:100]:
        return "hatanaka"
    return None


def _unwrap(layer: str, data: bytes, path) -> bytes:
    try:
        if layer == "gzip":
            import gzip

            return gzip.decompress(data)
        if layer == "bz2":
            import bz2

            return bz2.decompress(data)
        if layer == "zip":
            import io
            import zipfile

            with zipfile.ZipFile(io.BytesIO(data)) as zf:
                names = [n for n in zf.namelist() if not n.endswith("/")]
                if len(names) != 1:
                    raise InputError(path, f"zip archive holds {len(names)} files, expected one RINEX file")
                return zf.read(names[0])
        if layer == "Z":
            import ncompress

            return ncompress.decompress(data)
        if layer == "hatanaka":
            import warnings

            import hatanaka

            # crx2rnx reports a broken arc as a warning and returns the epochs around it: a corrupt stream
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                out = hatanaka.crx2rnx(data)
            if caught:
                raise ValueError(str(caught[0].message))
            return out
    except InputError:
        raise
    except (EOFError, ValueError, OSError) as err:
        msg = " ".join(str(err).split()) or type(err).__name__
        if isinstance(err, EOFError) or "ended before the end-of-stream" in msg:
            raise InputError(path, f"truncated {layer} stream (the file ends before the end-of-stream marker)") from None
        what = "Hatanaka (Compact RINEX)" if layer == "hatanaka" else layer
        raise InputError(path, f"corrupt {what} stream: {msg[:160]}") from None
    except Exception as err:  # each library has its own exception types; all mean a bad stream
        msg = " ".join(str(err).split()) or type(err).__name__
        what = "Hatanaka (Compact RINEX)" if layer == "hatanaka" else layer
        raise InputError(path, f"corrupt {what} stream: {msg[:160]}") from None
    raise AssertionError(layer)


def decompress_bytes(data: bytes, path=None) -> tuple[bytes, list[str]]:
    """Plain RINEX bytes of possibly compressed ``data`` and the layers removed (outermost first)."""
    layers: list[str] = []
    while (layer := compression_layers(data)) is not None:
        if len(layers) >= _MAX_LAYERS:
            raise InputError(path, f"more than {_MAX_LAYERS} nested compression layers ({', '.join(layers)}, ...)")
        data = _unwrap(layer, data, path)
        layers.append(layer)
    return data, layers


def read_rinex_bytes(path: str | Path, what: str = "RINEX file") -> tuple[bytes, list[str]]:
    """Bytes of a plain or compressed file, decompressed; (data, layers)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(path, f"cannot read {what}: {what} not found") from None
    except OSError as err:
        raise InputError(path, f"cannot read {what} ({err.strerror or err})") from None
    return decompress_bytes(data, path)


def read_rinex_text(path: str | Path, what: str = "RINEX file") -> tuple[str, list[str]]:
    """Text of a plain or compressed RINEX file (ASCII; other bytes become U+FFFD); (text, layers)."""
    data, layers = read_rinex_bytes(path, what)
    # DOS end-of-file marks (^Z) and NUL padding after the last record: RTKLIB and georinex ignore them
    if data[-1:] in (b"\x1a", b"\x00"):
        data = data.rstrip(b"\x1a\x00")
    return data.decode("ascii", errors="replace"), layers
