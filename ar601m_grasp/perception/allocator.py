"""The process's memory allocator set up for a detector that runs at the sensor's frame rate.

detect_handles allocates and frees the same temporaries at every frame (the frame's float32
rows, masks, neighbourhoods of (S, 64, 3), monomials of (S, 10, 64): about 10 MB). glibc hands
blocks above 128 KB back to the kernel (mmap, and trimming the heap's top), so the next frame
faults every page of them in again: 2,400-3,600 minor page faults and 6-9 ms of system CPU
per 640 x 480 frame, measured with getrusage on the synthetic frame and the mOSD scan
learn33; the quadric fits alone took 9.1 ms instead of 6.0 ms on learn33's first pass.
Keeping freed memory in the process (what ROS 2's real-time guidance does for a control
loop) removes those faults: 0 per frame after the first. The cost is that the process keeps
its peak heap (tens of MB for a 640 x 480 frame) instead of returning it between frames.

This is a process-wide setting: the node's main and the benches call it, a library import
does not.
"""

from __future__ import annotations

import ctypes
import ctypes.util

# glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
# Blocks up to this size come from the heap, not mmap: glibc's largest allowed threshold on
# 64-bit (DEFAULT_MMAP_THRESHOLD_MAX, 32 MiB); a 640 x 480 float64 frame is 7.4 MB.
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
# The heap's free top is returned to the kernel only beyond this: above a frame's peak.
TRIM_THRESHOLD_BYTES = 256 * 1024 * 1024


def retain_freed_memory() -> bool:
    """Make glibc keep freed memory for reuse (no mmap for blocks up to
    MMAP_THRESHOLD_BYTES, no trimming below TRIM_THRESHOLD_BYTES).

    Returns:
        True if set; False where the C library is not glibc (nothing is changed there).
    """
    name = ctypes.util.find_library('c')
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt, macOS neither)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
                and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
