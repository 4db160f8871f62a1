"""3D movable cellular automata (MCA) engine: numpy + numba only (see design/mca-model.md)."""

import os as _os

import kernelcache as _kernelcache

# cached kernels are re-compiled when any file of the package changed (kernelcache)
_kernelcache.install(_os.path.dirname(_os.path.abspath(__file__)))
