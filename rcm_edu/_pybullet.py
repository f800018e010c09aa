"""PyBullet, imported without the build-date line its C code writes when first imported.

pybullet 3.2.7 writes "pybullet build time: ..." from C straight to the process's file
descriptors. In a Jupyter kernel, text written to a descriptor (not through ``sys.stderr``)
is forwarded by a background thread and lands in whichever cell runs when it arrives, so a
notebook's stored outputs would change from run to run. rcm_edu imports pybullet from here.
Only the first import prints, so code that uses pybullet itself imports it after rcm_edu has
(``from rcm_edu import RCMSim`` first, as notebook 03 does); the other order shows the line.
"""

import ctypes
import os
import sys


def _import_quietly():
    """Import pybullet with descriptors 1 and 2 pointed at the null device, then restore them."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        import pybullet

        if os.name == "posix":  # C stdio buffers, before the descriptors go back (CDLL(None) is POSIX only)
            ctypes.CDLL(None).fflush(None)
    finally:
        for fd, copy in zip((1, 2), saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)
    return pybullet


pybullet = _import_quietly()
