"""perception.files: every format read back exactly; every malformed file refused (exit 2,
one line, no traceback), a huge header claim refused before anything is allocated."""

import io
import json
import struct
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import lzf
import numpy as np
import pytest

from ar601m_grasp.cli import main
from ar601m_grasp.perception.files import CloudFileError, load_cloud_file, load_pcd_fields

DATA = Path(__file__).resolve().parents[1].parent / 'shared' / 'data'
REAL_SCAN = DATA / 'mosd_learn_cylinders' / 'learn33.pcd'
HEIGHT, WIDTH = 6, 5


def _grid(seed: int = 0) -> np.ndarray:
    """An organised (H, W, 3) float32 cloud with a NaN pixel (no return)."""
    points = np.random.default_rng(seed).uniform(-1, 1, (HEIGHT, WIDTH, 3)).astype(np.float32)
    points[1, 2] = np.nan
    return points


def pcd_bytes(points: np.ndarray, mode: str, *, height: int | None = None,
              header: dict | None = None) -> bytes:
    """A PCD v0.7 file with fields label x y z rgba, as the mOSD scans have."""
    flat = points.reshape(-1, 3).astype('<f4')
    n = len(flat)
    height = height if height is not None else (points.shape[0] if points.ndim == 3 else 1)
    fields = {'FIELDS': 'label x y z rgba', 'SIZE': '4 4 4 4 4', 'TYPE': 'U F F F U',
              'COUNT': '1 1 1 1 1', 'WIDTH': str(n // height), 'HEIGHT': str(height),
              'VIEWPOINT': '0 0 0 1 0 0 0', 'POINTS': str(n), 'DATA': mode}
    fields.update(header or {})
    text = '# .PCD v0.7\nVERSION 0.7\n' + ''.join(f'{k} {v}\n' for k, v in fields.items())
    label = np.arange(n, dtype='<u4')
    rgba = np.full(n, 0xFF00FF00, dtype='<u4')
    if mode == 'ascii':
        rows = [f'{label[i]} ' + ' '.join(repr(float(v)) for v in flat[i]) + f' {rgba[i]}'
                for i in range(n)]
        return (text + '\n'.join(rows) + '\n').encode()
    if mode == 'binary':
        record = np.zeros(n, dtype=[('label', '<u4'), ('xyz', '<f4', 3), ('rgba', '<u4')])
        record['label'], record['xyz'], record['rgba'] = label, flat, rgba
        return text.encode() + record.tobytes()
    columns = label.tobytes() + b''.join(flat[:, i].tobytes() for i in range(3)) + \
        rgba.tobytes()
    packed = lzf.compress(columns)
    return text.encode() + struct.pack('<II', len(packed), len(columns)) + packed + b'\0' * 16


def ply_bytes(points: np.ndarray, fmt: str) -> bytes:
    """A PLY point cloud with x y z (float) and an rgb triple, then a face element."""
    flat = points.reshape(-1, 3)
    header = (f'ply\nformat {fmt} 1.0\ncomment test\nelement vertex {len(flat)}\n'
              'property float x\nproperty float y\nproperty float z\nproperty uchar red\n'
              'property uchar green\nproperty uchar blue\nelement face 0\n'
              'property list uchar int vertex_indices\nend_header\n')
    if fmt == 'ascii':
        return (header + ''.join(f'{x!r} {y!r} {z!r} 1 2 3\n'
                                 for x, y, z in flat.tolist())).encode()
    order = '<' if fmt == 'binary_little_endian' else '>'
    record = np.zeros(len(flat), dtype=[('xyz', f'{order}f4', 3), ('rgb', 'u1', 3)])
    record['xyz'] = flat
    return header.encode() + record.tobytes()


def npy_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _write(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


# --- what is read -------------------------------------------------------------------------

@pytest.mark.parametrize('mode', ['ascii', 'binary', 'binary_compressed'])
def test_pcd_keeps_the_organised_shape_and_nan(tmp_path, mode):
    points = _grid()
    read = load_cloud_file(_write(tmp_path, 'a.pcd', pcd_bytes(points, mode)))
    assert read.dtype == np.float64
    assert _same(read, points.astype(np.float64))


@pytest.mark.parametrize('mode', ['ascii', 'binary', 'binary_compressed'])
def test_pcd_fields_come_back_beside_the_points_in_their_own_type(tmp_path, mode):
    # The benches read the mOSD scans' labels this way: one PCD parser for the product
    # and the benches.
    points = _grid()
    fields = load_pcd_fields(_write(tmp_path, 'a.pcd', pcd_bytes(points, mode)),
                             ('label', 'rgba'))
    assert sorted(fields) == ['label', 'rgba', 'x', 'y', 'z']
    assert fields['label'].dtype == np.uint32 and fields['label'].shape == (HEIGHT, WIDTH)
    assert fields['label'].ravel().tolist() == list(range(HEIGHT * WIDTH))
    assert (fields['rgba'] == 0xFF00FF00).all()
    xyz = np.stack([fields[name] for name in 'xyz'], axis=-1)
    assert _same(xyz, points.astype(np.float64))


def test_a_missing_pcd_field_is_named(tmp_path):
    path = _write(tmp_path, 'a.pcd', pcd_bytes(_grid(), 'binary'))
    with pytest.raises(CloudFileError, match=r"without field\(s\) \['normal_x'\]"):
        load_pcd_fields(path, ('normal_x',))
    with pytest.raises(CloudFileError, match='.pcd files only'):
        load_pcd_fields(tmp_path / 'a.ply', ('label',))


def test_an_unorganised_pcd_is_n_by_3(tmp_path):
    points = _grid().reshape(-1, 3)
    read = load_cloud_file(_write(tmp_path, 'a.pcd', pcd_bytes(points, 'binary', height=1)))
    assert _same(read, points.astype(np.float64))


@pytest.mark.parametrize('fmt', ['ascii', 'binary_little_endian', 'binary_big_endian'])
def test_ply_vertices_come_back(tmp_path, fmt):
    points = _grid().reshape(-1, 3)
    read = load_cloud_file(_write(tmp_path, 'a.ply', ply_bytes(points, fmt)))
    assert _same(read, points.astype(np.float64))


@pytest.mark.parametrize('dtype', ['<f4', '>f8', '<f2'])
def test_npy_arrays_of_any_float_come_back(tmp_path, dtype):
    points = _grid().astype(dtype)
    assert _same(load_cloud_file(_write(tmp_path, 'a.npy', npy_bytes(points))),
                 points.astype(np.float64))
    fortran = np.asfortranarray(points.reshape(-1, 3))
    assert _same(load_cloud_file(_write(tmp_path, 'f.npy', npy_bytes(fortran))),
                 fortran.astype(np.float64))


def test_a_structured_npy_gives_its_xyz_fields(tmp_path):
    points = _grid().reshape(-1, 3)
    record = np.zeros(len(points), dtype=[('rgb', 'u4'), ('x', 'f4'), ('y', 'f4'), ('z', 'f8')])
    record['x'], record['y'], record['z'] = points.T
    read = load_cloud_file(_write(tmp_path, 's.npy', npy_bytes(record)))
    assert _same(read, points.astype(np.float64))


@pytest.mark.skipif(not REAL_SCAN.is_file(), reason='../shared/data is not beside the checkout')
def test_the_real_scan_reads_as_open3d_reads_it():
    import open3d as o3d

    ours = load_cloud_file(REAL_SCAN)
    assert ours.shape == (480, 640, 3)
    theirs = np.asarray(o3d.io.read_point_cloud(str(REAL_SCAN), remove_nan_points=False,
                                                remove_infinite_points=False).points)
    assert _same(ours.reshape(-1, 3), theirs)
    assert 100_000 < np.isfinite(ours).all(axis=-1).sum() < 307_200


# --- what is refused ----------------------------------------------------------------------

def _header_only_pcd() -> bytes:
    return pcd_bytes(_grid(), 'binary', header={'WIDTH': '75', 'HEIGHT': '50',
                                                 'POINTS': '3750'}).split(b'DATA binary\n')[0] \
        + b'DATA binary\n'


def _huge_ply() -> bytes:
    """183 KB whose header claims 98,903,623 vertices."""
    header = (b'ply\nformat binary_little_endian 1.0\nelement vertex 98903623\n'
              b'property float x\nproperty float y\nproperty float z\nend_header\n')
    return header + bytes(183_000 - len(header))


def _npy_with_header(text: str) -> bytes:
    header = text.encode('latin1')
    header += b' ' * (63 - (10 + len(header)) % 64) + b'\n'
    return b'\x93NUMPY\x01\x00' + struct.pack('<H', len(header)) + header


def _bit_flipped_npy() -> bytes:
    data = bytearray(npy_bytes(_grid()))
    data[12] ^= 0x40  # inside the header dict: "{'descr'..." loses its quote
    return bytes(data)


def _npz() -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, points=_grid())
    return buffer.getvalue()


def _corrupt_compressed() -> bytes:
    data = bytearray(pcd_bytes(_grid(), 'binary_compressed'))
    start = data.index(b'DATA binary_compressed\n') + len('DATA binary_compressed\n') + 8
    data[start] = 0xFF  # a back-reference before the start of the output
    return bytes(data)


BAD_FILES = {
    'empty.npy': b'',
    'empty.pcd': b'',
    'bit_flipped_header.npy': _bit_flipped_npy(),
    'claims_21.8_TiB.npy': _npy_with_header("{'descr': '<f8', 'fortran_order': False, "
                                            "'shape': (1000000000000, 3), }"),
    'npz_renamed.npy': _npz(),
    'complex.npy': npy_bytes(np.zeros((10, 3), dtype=complex)),
    'timedelta.npy': npy_bytes(np.zeros((10, 3), dtype='m8[s]')),
    'bool.npy': npy_bytes(np.zeros((10, 3), dtype=bool)),
    'int.npy': npy_bytes(np.zeros((10, 3), dtype=np.int16)),
    'object.npy': _npy_with_header("{'descr': '|O', 'fortran_order': False, 'shape': (4, 3), }"),
    'four_columns.npy': npy_bytes(np.zeros((10, 4))),
    'truncated.npy': npy_bytes(_grid())[:-7],
    'all_nan.npy': npy_bytes(np.full((10, 3), np.nan)),
    'zero_points.npy': npy_bytes(np.zeros((0, 3))),
    'points_1e12.pcd': pcd_bytes(_grid(), 'binary', header={'POINTS': '1e12'}),
    'width_2^31-1.pcd': pcd_bytes(_grid(), 'binary', height=1,
                                  header={'WIDTH': str(2**31 - 1), 'POINTS': str(2**31 - 1)}),
    'header_only.pcd': _header_only_pcd(),
    'width_height_not_points.pcd': pcd_bytes(_grid(), 'binary', header={'POINTS': '29'}),
    'no_x.pcd': pcd_bytes(_grid(), 'binary', header={'FIELDS': 'label a y z rgba'}),
    'x_unsigned.pcd': pcd_bytes(_grid(), 'binary', header={'TYPE': 'U U F F U'}),
    'sizes_disagree.pcd': pcd_bytes(_grid(), 'binary', header={'SIZE': '4 4 4 4'}),
    'unknown_data.pcd': pcd_bytes(_grid(), 'binary', header={'DATA': 'binary_zipped'}),
    'ascii_short.pcd': pcd_bytes(_grid(), 'ascii')[:-40],
    'ascii_word.pcd': pcd_bytes(_grid(), 'ascii').replace(b'4278255360\n', b'abc\n', 1),
    'compressed_cut.pcd': pcd_bytes(_grid(), 'binary_compressed')[:-200],
    'compressed_corrupt.pcd': _corrupt_compressed(),
    'compressed_wrong_size.pcd': pcd_bytes(_grid(), 'binary_compressed',
                                           header={'SIZE': '4 4 4 4 8'}),
    'no_data_line.pcd': b'VERSION 0.7\nFIELDS x y z\n' * 4000,
    'random.pcd': np.random.default_rng(1).bytes(5000),
    'huge_claim.ply': _huge_ply(),
    'text.ply': b'this is not a ply file',
    'no_vertex.ply': b'ply\nformat ascii 1.0\nelement face 3\nproperty float x\nend_header\n',
    'int_x.ply': ply_bytes(_grid(), 'ascii').replace(b'property float x', b'property int x'),
    'no_end_header.ply': b'ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n',
    'ascii_short.ply': ply_bytes(_grid(), 'ascii')[:-30],
    'binary_short.ply': ply_bytes(_grid(), 'binary_little_endian')[:-1],
    'unknown.txt': b'1 2 3\n',
}


def _refused(capsys, path: Path, *extra: str) -> str:
    status = main(['detect', str(path), *extra])
    captured = capsys.readouterr()
    assert status == 2, (path.name, status, captured)
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), (path.name, captured.err)
    assert 'Traceback' not in captured.err
    if '--json' in extra:  # one JSON object on stdout, failures included
        out = json.loads(captured.out)
        assert out['success'] is False and out['error'] == 'error', captured.out
    else:
        assert captured.out == ''
    return lines[0]


@pytest.mark.parametrize('name', sorted(BAD_FILES))
def test_a_bad_file_exits_2_with_one_line(tmp_path, capsys, name):
    message = _refused(capsys, _write(tmp_path, name, BAD_FILES[name]), '--json')
    assert name in message  # the line names the file


def test_the_messages_say_what_was_wrong(tmp_path, capsys):
    said = {name: _refused(capsys, _write(tmp_path, name, BAD_FILES[name]))
            for name in ('npz_renamed.npy', 'claims_21.8_TiB.npy', 'header_only.pcd',
                         'complex.npy', 'all_nan.npy', 'huge_claim.ply', 'no_x.pcd')}
    assert '.npz' in said['npz_renamed.npy']
    assert 'more than the maximum' in said['claims_21.8_TiB.npy']
    assert 'truncated' in said['header_only.pcd']
    assert 'floating point' in said['complex.npy']
    assert 'no finite point' in said['all_nan.npy']
    assert '98,903,623' in said['huge_claim.ply']
    assert "['x']" in said['no_x.pcd']


def test_the_maximum_is_configurable(tmp_path, capsys):
    path = _write(tmp_path, 'a.pcd', pcd_bytes(_grid(), 'binary'))
    message = _refused(capsys, path, '--max-file-points', str(HEIGHT * WIDTH - 1))
    assert 'more than the maximum of 29' in message
    assert load_cloud_file(path, max_points=HEIGHT * WIDTH).shape == (HEIGHT, WIDTH, 3)


TRILLION = 10**12
HUGE_CLAIMS = {  # each small, each claiming far more than it holds
    'huge.ply': (_huge_ply(), '98,903,623'),
    'big.ply': (_huge_ply()[:-1000] + bytes(2_000_000), '98,903,623'),
    'huge.npy': (BAD_FILES['claims_21.8_TiB.npy'], r'1,000,000,000,000|\(1000000000000, 3\)'),
    'binary.pcd': (pcd_bytes(_grid(), 'binary', height=1, header={
        'WIDTH': str(TRILLION), 'POINTS': str(TRILLION)}), '1,000,000,000,000'),
    'ascii.pcd': (pcd_bytes(_grid(), 'ascii', height=1, header={
        'WIDTH': str(TRILLION), 'POINTS': str(TRILLION)}), '1,000,000,000,000'),
    'compressed.pcd': (pcd_bytes(_grid(), 'binary_compressed', height=1, header={
        'WIDTH': str(TRILLION), 'POINTS': str(TRILLION)}), '1,000,000,000,000'),
}


@pytest.mark.parametrize('name', sorted(HUGE_CLAIMS))
@pytest.mark.parametrize('max_points', [10**6, 10**13])
def test_a_huge_claim_is_refused_fast_and_small(tmp_path, name, max_points):
    """Refused by the maximum, or (the maximum raised) by the file's size, before any
    allocation of the claimed size."""
    data, claim = HUGE_CLAIMS[name]
    candidate = _write(tmp_path, name, data)
    with pytest.raises(CloudFileError):  # once first: imports and caches are not the claim
        load_cloud_file(candidate, max_points=max_points)
    tracemalloc.start()
    started = time.perf_counter()
    with pytest.raises(CloudFileError, match=claim):
        load_cloud_file(candidate, max_points=max_points)
    seconds = time.perf_counter() - started
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert seconds < 0.5 and peak < 1_000_000, (seconds, peak)


def test_damaged_copies_never_raise_anything_but_cloud_file_error(tmp_path):
    """Seeded bit flips and truncations of every valid kind of file: each is read or
    refused with CloudFileError, nothing else (a stray exception would be a traceback)."""
    rng = np.random.default_rng(7)
    valid = {'a.npy': npy_bytes(_grid()), 'b.pcd': pcd_bytes(_grid(), 'binary'),
             'c.pcd': pcd_bytes(_grid(), 'binary_compressed'),
             'd.pcd': pcd_bytes(_grid(), 'ascii'),
             'e.ply': ply_bytes(_grid(), 'binary_little_endian'),
             'f.ply': ply_bytes(_grid(), 'ascii')}
    refused = 0
    for name, data in valid.items():
        for trial in range(40):
            damaged = bytearray(data)
            if trial % 2:
                damaged = damaged[:int(rng.integers(0, len(data)))]
            else:
                for _ in range(int(rng.integers(1, 4))):
                    damaged[int(rng.integers(0, min(len(data), 300)))] ^= 1 << int(
                        rng.integers(0, 8))
            path = _write(tmp_path, name, bytes(damaged))
            try:
                points = load_cloud_file(path, max_points=10_000)
            except CloudFileError as exc:
                refused += 1
                assert str(exc).startswith(str(path)) and '\n' not in str(exc)
            else:
                assert points.dtype == np.float64 and points.shape[-1] == 3
    assert refused >= 6 * 40 // 2  # every truncation at least (damaged headers mostly too)


def test_the_command_prints_one_line_and_json_alone(tmp_path):
    """As a user runs it: no traceback on stderr, nothing but JSON on stdout."""
    bad = _write(tmp_path, 'header_only.pcd', _header_only_pcd())
    run = subprocess.run([sys.executable, '-m', 'ar601m_grasp.cli', 'detect', str(bad),
                          '--json'], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and json.loads(run.stdout)['error'] == 'error'
    assert len(run.stderr.strip().splitlines()) == 1 and 'Traceback' not in run.stderr
    good = _write(tmp_path, 'table.pcd', pcd_bytes(_grid(), 'binary_compressed'))
    run = subprocess.run([sys.executable, '-m', 'ar601m_grasp.cli', 'detect', str(good),
                          '--json'], capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stderr  # a valid cloud with nothing on it
    assert json.loads(run.stdout)['points'] == HEIGHT * WIDTH
