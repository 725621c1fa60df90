"""perception.allocator: the detector's process keeps freed memory, so a frame's temporaries
are not faulted in from the kernel again at every frame (measured without it, in a fresh
process on a frame read from a file: 2,400-3,600 minor page faults per 640 x 480 frame).

In a fresh process: glibc's adaptive thresholds depend on what the process freed before
(rendering a frame raises them, reading one does not), so only a process of its own shows
what the setting changes.
"""

import os
import subprocess
import sys

import numpy as np

from ar601m_grasp.experiments import synthetic

MAX_FAULTS = 100  # pages (400 KB) in one frame: Python's own arenas, not the frame's ~10 MB

_PROBE = """
import resource, sys
import numpy as np
from ar601m_grasp.perception import HandleDetectorConfig, detect_handles
from ar601m_grasp.perception.allocator import retain_freed_memory
if sys.argv[2] == 'retain' and not retain_freed_memory():
    print('unsupported'); sys.exit(0)
cloud, config = np.load(sys.argv[1]), HandleDetectorConfig()
for _ in range(2):  # the heap grows to the frame's peak once
    detect_handles(cloud, config)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
found = detect_handles(cloud, config)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before, len(found))
"""


def _faults(path, mode: str) -> str:
    env = {**os.environ, 'OPENBLAS_NUM_THREADS': '1', 'PYTHONPATH': os.pathsep.join(sys.path)}
    run = subprocess.run([sys.executable, '-c', _PROBE, str(path), mode], capture_output=True,
                         text=True, timeout=120, env=env)
    assert run.returncode == 0, run.stderr
    return run.stdout.strip()


def test_a_frame_after_the_first_faults_no_memory_in(tmp_path):
    scene = synthetic.TabletopScene(objects=(
        synthetic.upright_cylinder(synthetic.DEFAULT_OBJECT_XY, 0.03, 0.15),))
    path = tmp_path / 'frame.npy'
    np.save(path, synthetic.render_scene(scene, seed=3).points)
    answer = _faults(path, 'retain')
    if answer == 'unsupported':
        return  # not glibc: retain_freed_memory changes nothing and says so
    faults, handles = (int(v) for v in answer.split())
    assert handles == 1 and faults < MAX_FAULTS, f'{faults} page faults in one frame'
