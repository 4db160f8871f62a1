"""dolfinx continuum substrate: explicit hypoelastic dynamics, modal analysis (dolfinx calls stay in here)."""

import os as _os

import kernelcache as _kernelcache

# cached kernels are re-compiled when any file of the package changed (kernelcache)
_kernelcache.install(_os.path.dirname(_os.path.abspath(__file__)))
