#!/usr/bin/env bash
# Idempotent set-up on Debian 12: Debian packages for the FEniCSx stack, a venv that sees
# them (--system-site-packages), and an editable install of this project (--no-deps, so pip
# never replaces Debian's numpy/numba/petsc4py that dolfinx is compiled against).
set -euo pipefail
cd "$(dirname "$0")/.."
PKGS="python3-dolfinx python3-petsc4py python3-slepc4py python3-gmsh python3-meshio python3-h5py \
python3-pyfftw python3-numba python3-scipy python3-matplotlib python3-tqdm python3-venv \
python3-pytest python3-pytest-xdist python3-hypothesis python3-setuptools openmpi-bin"
missing=""
for p in $PKGS; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  echo "setup: installing Debian packages:$missing"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing
fi
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv (system site packages visible)"
  /usr/bin/python3 -m venv --system-site-packages .venv
fi
stamp=.venv/.hybrid-installed
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
  echo "setup: editable install"
  .venv/bin/python -m pip install --quiet --no-deps --no-build-isolation -e .
  touch "$stamp"
fi
