"""A small PCD (PCL point cloud) reader for the benches: v0.7 headers, binary and
binary_compressed (LZF) data, one value per field. The benches' data only: the product
reads clouds from ROS messages.

LZF decompression (M. Lehmann's format, as PCL writes it) is done here in Python: a scan
of 640 x 480 points takes under a second, and no extra package is needed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ar601m_grasp.errors import InvalidInputError

_TYPES = {('F', 4): '<f4', ('F', 8): '<f8', ('U', 1): '<u1', ('U', 2): '<u2',
          ('U', 4): '<u4', ('I', 1): '<i1', ('I', 2): '<i2', ('I', 4): '<i4'}
_LITERAL_LIMIT = 32  # LZF control bytes below this start a literal run
_LONG_MATCH = 7  # a back-reference length code of 7 continues in the next byte
_HEADER_KEYS = ('FIELDS', 'SIZE', 'TYPE', 'WIDTH', 'HEIGHT', 'POINTS', 'DATA')


def lzf_decompress(data: bytes, size: int) -> bytes:
    """LZF-decompress data into exactly size bytes."""
    out = bytearray(size)
    i = o = 0
    while i < len(data):
        ctrl = data[i]
        i += 1
        if ctrl < _LITERAL_LIMIT:
            length = ctrl + 1
            out[o:o + length] = data[i:i + length]
            i += length
            o += length
            continue
        length = ctrl >> 5
        ref = o - ((ctrl & 0x1F) << 8) - 1
        if length == _LONG_MATCH:
            length += data[i]
            i += 1
        ref -= data[i]
        i += 1
        length += 2
        if ref < 0 or o + length > size:
            raise InvalidInputError('corrupt LZF data: a back-reference leaves the buffer')
        if ref + length <= o:
            out[o:o + length] = out[ref:ref + length]
        else:  # overlapping copy: a run that repeats itself
            for k in range(length):
                out[o + k] = out[ref + k]
        o += length
    if o != size:
        raise InvalidInputError(f'corrupt LZF data: {o} bytes decoded, {size} expected')
    return bytes(out)


def read_pcd(path: str | Path) -> dict[str, np.ndarray]:
    """The fields of a PCD file as arrays (HEIGHT, WIDTH) by name (e.g. 'x', 'label').

    Raises:
        InvalidInputError: not a PCD v0.7 file with binary or binary_compressed data and
            one value per field.
    """
    raw = Path(path).read_bytes()
    header: dict[str, list[str]] = {}
    pos = 0
    while 'DATA' not in header:
        end = raw.find(b'\n', pos)
        if end < 0:
            raise InvalidInputError(f'{path}: no DATA line in the PCD header')
        line = raw[pos:end].decode('ascii', errors='replace').strip()
        pos = end + 1
        if line and not line.startswith('#'):
            key, *values = line.split()
            header[key] = values
    missing = [key for key in _HEADER_KEYS if key not in header]
    if missing:
        raise InvalidInputError(f'{path}: the PCD header lacks {missing}')
    if any(int(c) != 1 for c in header.get('COUNT', ['1'] * len(header['FIELDS']))):
        raise InvalidInputError(f'{path}: only fields of COUNT 1 are supported')
    width, height = int(header['WIDTH'][0]), int(header['HEIGHT'][0])
    count = width * height
    dtypes = []
    for name, size, kind in zip(header['FIELDS'], header['SIZE'], header['TYPE'], strict=True):
        key = (kind, int(size))
        if key not in _TYPES:
            raise InvalidInputError(f'{path}: field {name} has unsupported type {key}; '
                                    f'valid: {sorted(_TYPES)}')
        dtypes.append((name, np.dtype(_TYPES[key])))
    mode = header['DATA'][0]
    if mode == 'binary':
        record = np.dtype(dtypes)
        table = np.frombuffer(raw, dtype=record, count=count, offset=pos)
        return {name: table[name].reshape(height, width).copy() for name, _ in dtypes}
    if mode != 'binary_compressed':
        raise InvalidInputError(f'{path}: DATA {mode} is not supported; valid: binary, '
                                'binary_compressed')
    compressed, size = (int(v) for v in np.frombuffer(raw, '<u4', count=2, offset=pos))
    data = lzf_decompress(raw[pos + 8:pos + 8 + compressed], size)
    fields, offset = {}, 0
    for name, dtype in dtypes:  # compressed data is stored field by field
        fields[name] = np.frombuffer(data, dtype=dtype, count=count,
                                     offset=offset).reshape(height, width).copy()
        offset += dtype.itemsize * count
    return fields
