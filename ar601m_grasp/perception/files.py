"""Point cloud files (.npy, .pcd, .ply) read with every claim of their header checked.

We parse the three formats ourselves (numpy, and python-lzf for PCD's binary_compressed)
rather than through open3d, because open3d's readers trust the header: a header-only PCD
reads as thousands of points at the origin, a PLY of 183 KB claiming 98.9 million vertices
allocates gigabytes before it fails, warnings go to stdout, and an organised cloud loses its
(H, W) shape. Here a header is validated in full, and its sizes are compared with the file's
size and with ``max_points`` before any array is allocated; only then is the data read.
Bytes after the declared data are ignored, as PCL's reader does (PCL's own
binary_compressed writer leaves some).

What comes out: float64 x, y, z [m] in the file's frame, (N, 3), or (H, W, 3) where the
format carries an organised cloud's width and height (PCD, or a 3-d .npy). NaN rows (no
return) are kept; a file without any finite point is refused.
"""

from __future__ import annotations

import ast
import math
import re
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ar601m_grasp.errors import InvalidInputError

# A bound on what one file may hold, so a header's claim is refused before it is believed:
# 20 million points are 480 MB as float64 x, y, z; a 640x480 depth frame has 307,200.
MAX_FILE_POINTS = 20_000_000
_XYZ = ('x', 'y', 'z')
_MAX_HEADER_BYTES = 1 << 16  # far more than any real header's few hundred bytes
# An ascii number needs at least one character and one separator.
_MIN_ASCII_BYTES_PER_VALUE = 2
# An ascii number in a cloud file is never longer than this (a float's full repr is 24).
_MAX_ASCII_BYTES_PER_VALUE = 64
# LZF turns at most 3 bytes into a back-reference of 264 bytes: a bound on a header's
# uncompressed size claim that is checked before decompressing.
_LZF_MAX_RATIO = 264 / 3
SUFFIXES = ('.npy', '.pcd', '.ply')


class CloudFileError(InvalidInputError):
    """A cloud file is missing, malformed, inconsistent or larger than allowed."""


@dataclass(frozen=True)
class _Field:
    """One scalar field of a record: name, numpy dtype, byte offset in the record."""

    name: str
    dtype: np.dtype
    offset: int


def load_cloud_file(path: Path | str, *, max_points: int = MAX_FILE_POINTS) -> np.ndarray:
    """x, y, z [m] of a .npy, .pcd or .ply cloud: float64 (N, 3), or (H, W, 3) if organised.

    Args:
        path: the file; its suffix picks the format.
        max_points: a file declaring more points is refused before its data are read.

    Raises:
        CloudFileError: the file is missing, of an unknown kind, malformed, truncated, has
            no x, y, z fields of floating point, declares more than max_points, or holds no
            finite point. The message names the file and says what is valid.
    """
    path = Path(path)
    if not path.is_file():
        raise CloudFileError(f'cloud file not found: {path}')
    if max_points < 1:
        raise CloudFileError(f'max_points must be >= 1, got {max_points}')
    readers = {'.npy': _read_npy, '.pcd': _read_pcd, '.ply': _read_ply}
    size = path.stat().st_size
    suffix = path.suffix.lower()
    if suffix not in readers:
        raise CloudFileError(f'{path}: unknown cloud format {suffix!r}; valid: '
                             + ', '.join(SUFFIXES))
    if size == 0:
        raise CloudFileError(f'{path}: the file is empty (0 bytes)')
    try:
        with open(path, 'rb') as handle:
            points = readers[suffix](handle, size, max_points)
    except CloudFileError as exc:
        raise CloudFileError(f'{path}: {exc}') from None
    except OSError as exc:
        raise CloudFileError(f'{path}: cannot be read ({exc.strerror or exc})') from None
    if not np.isfinite(points).all(axis=-1).any():
        raise CloudFileError(f'{path}: no finite point: all {points.size // 3:,} points are '
                             'NaN or infinite (a cloud needs at least one return)')
    return points


def load_pcd_fields(path: Path | str, names: tuple[str, ...], *,
                    max_points: int = MAX_FILE_POINTS) -> dict[str, np.ndarray]:
    """x, y, z [m] (float64) and the named scalar fields (their own dtype) of a .pcd file,
    each (H, W) if organised, else (N,), with every header claim checked as in
    load_cloud_file (e.g. an mOSD scan's 'label' beside its points).

    Raises:
        CloudFileError: as load_cloud_file, or a named field is missing or not scalar.
    """
    path = Path(path)
    if path.suffix.lower() != '.pcd':
        raise CloudFileError(f'{path}: fields are read from .pcd files only')
    if not path.is_file():
        raise CloudFileError(f'cloud file not found: {path}')
    try:
        with open(path, 'rb') as handle:
            xyz, extra = _read_pcd_fields(handle, path.stat().st_size, max_points, names)
    except CloudFileError as exc:
        raise CloudFileError(f'{path}: {exc}') from None
    except OSError as exc:
        raise CloudFileError(f'{path}: cannot be read ({exc.strerror or exc})') from None
    return {'x': xyz[..., 0], 'y': xyz[..., 1], 'z': xyz[..., 2], **extra}


def _check_count(count: int, max_points: int, what: str) -> None:
    if count <= 0:
        raise CloudFileError(f'{what} declares {count} points; a cloud needs at least one')
    if count > max_points:
        raise CloudFileError(f'{what} declares {count:,} points, more than the maximum of '
                             f'{max_points:,} (max_points, --max-file-points)')


def _check_float(name: str, dtype: np.dtype, what: str) -> None:
    if dtype.kind != 'f':
        raise CloudFileError(f'{what} field {name!r} is {dtype}; x, y, z must be floating '
                             'point metres (float32 or float64)')


def _read_exact(handle, size: int, what: str) -> bytes:
    data = handle.read(size)
    if len(data) < size:
        raise CloudFileError(f'truncated: {what} needs {size:,} bytes of data, the file '
                             f'holds {len(data):,}')
    return data


# --- .npy ------------------------------------------------------------------------------

def _read_npy(handle, file_size: int, max_points: int) -> np.ndarray:
    magic = handle.read(6)
    if magic[:2] == b'PK':
        raise CloudFileError('a zip archive (an .npz?), not a .npy array; save one array '
                             'with numpy.save')
    if magic != b'\x93NUMPY':
        raise CloudFileError('not a .npy file (no \\x93NUMPY signature); save the array '
                             'with numpy.save')
    version = handle.read(2)
    if len(version) < 2 or version[0] not in (1, 2, 3):
        raise CloudFileError(f'unknown .npy format version {tuple(version)}; valid: 1, 2, 3')
    length_format = '<H' if version[0] == 1 else '<I'
    length_bytes = handle.read(struct.calcsize(length_format))
    if len(length_bytes) < struct.calcsize(length_format):
        raise CloudFileError('truncated .npy header')
    (header_length,) = struct.unpack(length_format, length_bytes)
    if header_length > _MAX_HEADER_BYTES:
        raise CloudFileError(f'.npy header of {header_length:,} bytes; valid: up to '
                             f'{_MAX_HEADER_BYTES:,}')
    header = _read_exact(handle, header_length, 'the .npy header')
    dtype, shape, fortran = _parse_npy_header(header)
    if dtype.hasobject:
        raise CloudFileError(f'the array holds Python objects ({dtype}); x, y, z must be '
                             'floating point metres')
    if dtype.names is not None:
        missing = [name for name in _XYZ if name not in dtype.names]
        if missing:
            raise CloudFileError(f'structured array without field(s) {missing}; it has '
                                 f'{list(dtype.names)}')
        field_types: Mapping[str, tuple] = dtype.fields or {}
        for name in _XYZ:
            _check_float(name, field_types[name][0], "the array's")
        if len(shape) not in (1, 2):
            raise CloudFileError(f'a structured cloud must have shape (N,) or (H, W), got '
                                 f'{shape}')
        grid = shape
    else:
        if len(shape) not in (2, 3) or shape[-1] != len(_XYZ):
            raise CloudFileError(f'need an (N, 3) or (H, W, 3) array of x, y, z [m], got '
                                 f'shape {shape}')
        if dtype.kind != 'f':
            raise CloudFileError(f'the array is {dtype}; x, y, z must be floating point '
                                 'metres (float32 or float64)')
        grid = shape[:-1]
    count = math.prod(grid)
    _check_count(count, max_points, 'the .npy header')
    size = math.prod(shape) * dtype.itemsize
    available = file_size - handle.tell()
    if size > available:
        raise CloudFileError(f'truncated: the header declares shape {shape} of {dtype} '
                             f'({size:,} bytes), the file holds {available:,}')
    # fromfile reads into a new, writable array; the size was checked against the file.
    array = np.fromfile(handle, dtype=dtype, count=math.prod(shape))
    array = array.reshape(shape, order='F' if fortran else 'C')
    if dtype.names is not None:
        xyz = np.stack([array[name] for name in _XYZ], axis=-1)
    else:
        xyz = array
    return np.ascontiguousarray(xyz, dtype=np.float64).reshape(*grid, len(_XYZ))


def _parse_npy_header(header: bytes) -> tuple[np.dtype, tuple[int, ...], bool]:
    """(dtype, shape, fortran_order) of a .npy header dict, each checked."""
    try:
        meta = ast.literal_eval(header.decode('latin1'))
    except (ValueError, SyntaxError, UnicodeDecodeError, MemoryError, RecursionError):
        raise CloudFileError('malformed .npy header (not a Python dict literal)') from None
    if not isinstance(meta, dict) or set(meta) != {'descr', 'fortran_order', 'shape'}:
        raise CloudFileError('malformed .npy header: need exactly the keys descr, '
                             'fortran_order, shape')
    shape, fortran = meta['shape'], meta['fortran_order']
    if not (isinstance(shape, tuple) and all(isinstance(n, int) and n >= 0 for n in shape)):
        raise CloudFileError(f'malformed .npy header: shape {shape!r} is not a tuple of '
                             'whole numbers')
    if not isinstance(fortran, bool):
        raise CloudFileError(f'malformed .npy header: fortran_order {fortran!r} is not a bool')
    try:
        dtype = np.lib.format.descr_to_dtype(meta['descr'])
    except (TypeError, ValueError, KeyError, AttributeError, SyntaxError):
        raise CloudFileError(f'malformed .npy header: unknown dtype {meta["descr"]!r}') from None
    return dtype, shape, fortran


# --- .pcd ------------------------------------------------------------------------------

_PCD_TYPES = {'F': 'f', 'I': 'i', 'U': 'u'}
_PCD_DATA = ('ascii', 'binary', 'binary_compressed')


def _header_lines(handle, end: re.Pattern, end_name: str, what: str
                  ) -> tuple[list[str], str]:
    """The header's lines up to and including the one matching end, read line by line
    within _MAX_HEADER_BYTES; the data start at handle.tell() afterwards."""
    lines: list[str] = []
    used = 0
    while used <= _MAX_HEADER_BYTES:
        raw = handle.readline(_MAX_HEADER_BYTES + 1)
        if not raw:
            break
        used += len(raw)
        try:
            line = raw.decode('ascii').strip()
        except UnicodeDecodeError:
            raise CloudFileError(f'{what} header has a non-ascii line ({raw[:16]!r}...)'
                                 ) from None
        if end.match(line):
            return lines, line
        lines.append(line)
    raise CloudFileError(f'{what} header without its {end_name} line in the '
                         f'first {_MAX_HEADER_BYTES:,} bytes: not a {what} file, or cut short')


def _whole(text: str, key: str, what: str) -> int:
    if not re.fullmatch(r'[+]?\d{1,19}', text):
        raise CloudFileError(f'{what} {key} {text!r} is not a whole number')
    return int(text)


def _read_pcd(handle, file_size: int, max_points: int) -> np.ndarray:
    xyz, _ = _read_pcd_fields(handle, file_size, max_points, ())
    return xyz


def _read_pcd_fields(handle, file_size: int, max_points: int, extra: tuple[str, ...]
                     ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """x, y, z ((H, W, 3) if organised, else (N, 3)) and the fields named in extra."""
    lines, data_line = _header_lines(handle, re.compile(r'^DATA\b'), 'DATA', 'PCD')
    header: dict[str, list[str]] = {}
    for line in lines:
        if not line or line.startswith('#'):
            continue
        key, *values = line.split()
        header[key.upper()] = values
    for key in ('FIELDS', 'SIZE', 'TYPE', 'WIDTH', 'HEIGHT'):
        if key not in header:
            raise CloudFileError(f'PCD header without {key} (need FIELDS, SIZE, TYPE, WIDTH, '
                                 'HEIGHT, POINTS and DATA)')
    names, sizes, types = header['FIELDS'], header['SIZE'], header['TYPE']
    counts = header.get('COUNT', ['1'] * len(names))
    if not (len(names) == len(sizes) == len(types) == len(counts)) or not names:
        raise CloudFileError(f'PCD header: FIELDS, SIZE, TYPE and COUNT must list the same '
                             f'number of entries, got {len(names)}, {len(sizes)}, '
                             f'{len(types)}, {len(counts)}')
    width = _whole(_single(header, 'WIDTH'), 'WIDTH', 'PCD')
    height = _whole(_single(header, 'HEIGHT'), 'HEIGHT', 'PCD')
    points = _whole(_single(header, 'POINTS'), 'POINTS', 'PCD') if 'POINTS' in header else \
        width * height
    _check_count(points, max_points, 'the PCD header')
    _check_count(width * height, max_points, 'the PCD header (WIDTH x HEIGHT)')
    if width * height != points:
        raise CloudFileError(f'PCD header: WIDTH x HEIGHT = {width} x {height} = '
                             f'{width * height:,} but POINTS {points:,}')
    fields, record = _pcd_fields(names, sizes, types, counts, extra)
    mode = data_line.split()[1].lower() if len(data_line.split()) == 2 else ''
    if mode not in _PCD_DATA:
        raise CloudFileError(f'PCD {data_line!r}: valid DATA kinds: ' + ', '.join(_PCD_DATA))
    available = file_size - handle.tell()
    wanted = (*_XYZ, *extra)
    if mode == 'ascii':
        per_point = sum(_whole(c, 'COUNT', 'PCD') for c in counts)
        table = _read_ascii_table(handle, available, points, per_point,
                                  [sum(_whole(c, 'COUNT', 'PCD') for c in counts[:i])
                                   for i in (names.index(n) for n in wanted)], 'PCD')
        by_name = {name: table[:, k].astype(fields[name].dtype) if name in extra
                   else table[:, k] for k, name in enumerate(wanted)}
    elif mode == 'binary':
        if points * record > available:
            raise CloudFileError(f'truncated: {points:,} points of {record} bytes need '
                                 f'{points * record:,} bytes of data, the file holds '
                                 f'{available:,}')
        data = _read_exact(handle, points * record, f'{points:,} points')
        by_name = _gather(data, fields, points, record, interleaved=True)
    else:
        by_name = _read_pcd_compressed(handle, available, fields, points, record)
    shape = (height, width) if height > 1 else (points,)
    xyz = np.stack([np.asarray(by_name[name], dtype=np.float64) for name in _XYZ], axis=-1)
    return xyz.reshape(*shape, 3), {name: by_name[name].reshape(shape) for name in extra}


def _single(header: dict[str, list[str]], key: str) -> str:
    values = header[key]
    if len(values) != 1:
        raise CloudFileError(f'PCD header: {key} needs one value, got {values}')
    return values[0]


def _pcd_fields(names, sizes, types, counts, extra: tuple[str, ...] = ()
                ) -> tuple[dict[str, _Field], int]:
    """The x, y, z fields and those named in extra (name -> _Field), and the record size
    [bytes], of a PCD header."""
    fields: dict[str, _Field] = {}
    offset = 0
    for name, size_text, kind, count_text in zip(names, sizes, types, counts, strict=True):
        size = _whole(size_text, 'SIZE', 'PCD')
        count = _whole(count_text, 'COUNT', 'PCD')
        if kind.upper() not in _PCD_TYPES or size not in (1, 2, 4, 8) or count < 1:
            raise CloudFileError(f'PCD field {name!r}: TYPE {kind} SIZE {size} COUNT {count}; '
                                 'valid: TYPE F, I or U, SIZE 1, 2, 4 or 8, COUNT >= 1')
        dtype = np.dtype(f'<{_PCD_TYPES[kind.upper()]}{size}')
        if name in _XYZ or name in extra:
            if name in fields:
                raise CloudFileError(f'PCD field {name!r} appears twice')
            if count != 1:
                raise CloudFileError(f'PCD field {name!r} has COUNT {count}; valid: 1')
            if name in _XYZ:
                _check_float(name, dtype, 'PCD')
            fields[name] = _Field(name, dtype, offset)
        offset += size * count
    missing = [name for name in (*_XYZ, *extra) if name not in fields]
    if missing:
        raise CloudFileError(f'PCD without field(s) {missing}; it has {names} (x, y, z are '
                             'needed)')
    return fields, offset


def _read_pcd_compressed(handle, available: int, fields: dict[str, _Field], points: int,
                         record: int) -> dict[str, np.ndarray]:
    sizes = handle.read(8)
    if len(sizes) < 8:
        raise CloudFileError('truncated: binary_compressed data without their two sizes')
    compressed, uncompressed = struct.unpack('<II', sizes)
    if uncompressed != points * record:
        raise CloudFileError(f'binary_compressed data of {uncompressed:,} bytes, but '
                             f'{points:,} points of {record} bytes need {points * record:,}')
    if compressed > available - len(sizes):
        raise CloudFileError(f'truncated: {compressed:,} compressed bytes declared, the file '
                             f'holds {available - len(sizes):,}')
    if uncompressed > compressed * _LZF_MAX_RATIO:
        raise CloudFileError(f'{compressed:,} compressed bytes cannot hold {uncompressed:,} '
                             'bytes of LZF data')
    import lzf  # python-lzf: only PCD's binary_compressed needs it

    try:
        data = lzf.decompress(_read_exact(handle, compressed, 'compressed data'), uncompressed)
    except ValueError as exc:
        raise CloudFileError(f'corrupt binary_compressed data ({exc})') from None
    if data is None or len(data) != uncompressed:
        raise CloudFileError(f'corrupt binary_compressed data: they do not decompress to the '
                             f'declared {uncompressed:,} bytes')
    return _gather(data, fields, points, record, interleaved=False)


def _gather(data: bytes, fields: dict[str, _Field], points: int, record: int, *,
            interleaved: bool) -> dict[str, np.ndarray]:
    """Each field's values (points,) (a copy, in its dtype) from records (interleaved) or
    PCD's compressed layout, where each field's values for all points come one after the
    other (offset x points)."""
    values = {}
    for name, field in fields.items():
        if interleaved:
            column = np.ndarray((points,), dtype=field.dtype, buffer=data, offset=field.offset,
                                strides=(record,))
        else:
            column = np.frombuffer(data, dtype=field.dtype, count=points,
                                   offset=field.offset * points)
        values[name] = column.copy()
    return values


def _read_ascii_table(handle, available: int, rows: int, values: int, columns: list[int],
                      what: str) -> np.ndarray:
    """Columns (rows, len(columns)) float64 of the first rows lines of values numbers each."""
    if rows * values * _MIN_ASCII_BYTES_PER_VALUE > available + 1:
        raise CloudFileError(f'truncated: {rows:,} points of {values} ascii values need at '
                             f'least {rows * values * _MIN_ASCII_BYTES_PER_VALUE:,} bytes, '
                             f'the file holds {available:,}')
    limit = rows * values * _MAX_ASCII_BYTES_PER_VALUE
    lines = handle.read(min(available, limit)).split(b'\n', rows)[:rows]
    if len(lines) < rows:
        raise CloudFileError(f'truncated: {what} declares {rows:,} points, the file has fewer '
                             'lines of data')
    tokens = b' '.join(lines).split()
    if len(tokens) != rows * values:
        raise CloudFileError(f'{what} data: {rows:,} points of {values} values need '
                             f'{rows * values:,} numbers, found {len(tokens):,}')
    try:
        table = np.array(tokens).astype(np.float64).reshape(rows, values)
    except ValueError:
        bad = next(token for token in tokens if not _is_number(token))
        raise CloudFileError(f'{what} data: {bad[:20]!r} is not a number') from None
    return np.ascontiguousarray(table[:, columns])


def _is_number(token: bytes) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


# --- .ply ------------------------------------------------------------------------------

_PLY_TYPES = {
    'char': 'i1', 'int8': 'i1', 'uchar': 'u1', 'uint8': 'u1', 'short': 'i2', 'int16': 'i2',
    'ushort': 'u2', 'uint16': 'u2', 'int': 'i4', 'int32': 'i4', 'uint': 'u4', 'uint32': 'u4',
    'float': 'f4', 'float32': 'f4', 'double': 'f8', 'float64': 'f8',
}
_PLY_FORMATS = {'ascii': '', 'binary_little_endian': '<', 'binary_big_endian': '>'}


@dataclass(frozen=True)
class _PlyElement:
    name: str
    count: int
    properties: tuple[tuple[str, str], ...]  # (name, type); type 'list' for list properties


def _read_ply(handle, file_size: int, max_points: int) -> np.ndarray:
    first = handle.readline(8)
    if first.rstrip(b'\r\n') != b'ply':
        raise CloudFileError('not a PLY file (its first line must be "ply")')
    lines, _ = _header_lines(handle, re.compile(r'^end_header$'), 'end_header', 'PLY')
    fmt, elements = _parse_ply_header(lines)
    names = [element.name for element in elements]
    if 'vertex' not in names:
        raise CloudFileError(f'PLY without a vertex element; it has {names}')
    before = elements[:names.index('vertex')]
    vertex = elements[names.index('vertex')]
    _check_count(vertex.count, max_points, 'the PLY header (element vertex)')
    props = dict(vertex.properties)
    missing = [name for name in _XYZ if name not in props]
    if missing:
        raise CloudFileError(f'PLY vertex without propert(ies) {missing}; it has '
                             f'{list(props)}')
    if 'list' in props.values():
        raise CloudFileError('PLY vertex with a list property: not a point cloud')
    for name in _XYZ:
        _check_float(name, np.dtype(_PLY_TYPES[props[name]]), 'PLY vertex')
    available = file_size - handle.tell()
    if fmt == 'ascii':
        for element in before:
            for _ in range(element.count):
                if not handle.readline():
                    raise CloudFileError(f'truncated: PLY element {element.name} declares '
                                         f'{element.count:,} lines')
        available = file_size - handle.tell()
        columns = [next(i for i, (n, _) in enumerate(vertex.properties) if n == name)
                   for name in _XYZ]
        return _read_ascii_table(handle, available, vertex.count, len(vertex.properties),
                                 columns, 'PLY')
    order = _PLY_FORMATS[fmt]
    skip = 0
    for element in before:
        if any(kind == 'list' for _, kind in element.properties):
            raise CloudFileError(f'PLY element {element.name} with a list property before '
                                 'the vertices: not supported (put the vertex element first)')
        skip += element.count * sum(np.dtype(_PLY_TYPES[k]).itemsize
                                    for _, k in element.properties)
    fields: dict[str, _Field] = {}
    offset = 0
    for name, kind in vertex.properties:
        dtype = np.dtype(order + _PLY_TYPES[kind])
        if name in _XYZ:
            fields[name] = _Field(name, dtype, offset)
        offset += dtype.itemsize
    need = skip + vertex.count * offset
    if need > available:
        raise CloudFileError(f'truncated: {vertex.count:,} vertices of {offset} bytes need '
                             f'{need:,} bytes of data, the file holds {available:,}')
    handle.seek(skip, 1)
    data = _read_exact(handle, vertex.count * offset, f'{vertex.count:,} vertices')
    values = _gather(data, fields, vertex.count, offset, interleaved=True)
    return np.stack([np.asarray(values[name], dtype=np.float64) for name in _XYZ], axis=1)


def _parse_ply_header(lines: list[str]) -> tuple[str, list[_PlyElement]]:
    fmt = ''
    elements: list[_PlyElement] = []
    for line in lines:
        words = line.split()
        if not words or words[0] in ('comment', 'obj_info'):
            continue
        if words[0] == 'format':
            if len(words) != 3 or words[1] not in _PLY_FORMATS or words[2] != '1.0':
                raise CloudFileError(f'PLY {line!r}: valid formats: '
                                     + ', '.join(f'{f} 1.0' for f in _PLY_FORMATS))
            fmt = words[1]
        elif words[0] == 'element':
            if len(words) != 3:
                raise CloudFileError(f'PLY {line!r}: valid: element NAME COUNT')
            elements.append(_PlyElement(words[1], _whole(words[2], 'element count', 'PLY'),
                                        ()))
        elif words[0] == 'property':
            if not elements:
                raise CloudFileError(f'PLY {line!r} before any element')
            if len(words) == 3 and words[1] in _PLY_TYPES:
                prop = (words[2], words[1])
            elif len(words) == 5 and words[1] == 'list' and words[2] in _PLY_TYPES \
                    and words[3] in _PLY_TYPES:
                prop = (words[4], 'list')
            else:
                raise CloudFileError(f'PLY {line!r}: valid: property TYPE NAME or property '
                                     'list COUNT_TYPE TYPE NAME, with TYPE one of '
                                     + ', '.join(sorted(set(_PLY_TYPES))))
            last = elements[-1]
            elements[-1] = _PlyElement(last.name, last.count, (*last.properties, prop))
        else:
            raise CloudFileError(f'PLY header line {line!r} is not format, element, property, '
                                 'comment or obj_info')
    if not fmt:
        raise CloudFileError('PLY header without a format line')
    return fmt, elements
