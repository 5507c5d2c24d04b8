#!/usr/bin/env bash
# Run the test suite inside a Debian 13 (trixie) root: dolfinx 0.9, YADE 2025.2, Python 3.13.
# Proves the release this machine is not on. Needs root, debootstrap, ~4.5 GB and a few minutes
# the first time; later runs reuse the root. Usage: bash bench/debian13.sh [ROOT_DIR] [pytest args]
# or, for a make target instead of the tests, bash bench/debian13.sh ROOT_DIR make TARGET [VAR=VALUE]
# (its outputs stay in ROOT_DIR/work/multiscale until the next run)
set -euo pipefail
ROOT_DIR=${1:-/var/tmp/multiscale-debian13}
shift || true
PROJECT=$(cd "$(dirname "$0")/.." && pwd)
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
PKGS="yade python3-dolfinx python3-petsc4py python3-mpi4py openmpi-bin python3-h5py python3-venv python3-pip \
python3-setuptools python3-numpy python3-scipy python3-matplotlib python3-pytest python3-gmsh make procps"

command -v debootstrap >/dev/null || { apt-get update -qq && apt-get install -y -qq debootstrap; }
if [ ! -f "$ROOT_DIR/.multiscale-ready" ]; then
  if [ ! -x "$ROOT_DIR/usr/bin/apt-get" ]; then
    echo "debootstrap trixie into $ROOT_DIR ..."
    debootstrap --variant=minbase trixie "$ROOT_DIR" "$MIRROR"
  fi
fi

cleanup() {
  for m in work proc sys dev/pts dev; do umount -l "$ROOT_DIR/$m" 2>/dev/null || true; done
}
trap cleanup EXIT
mount --bind /proc "$ROOT_DIR/proc"
mount --bind /sys "$ROOT_DIR/sys"
mount --bind /dev "$ROOT_DIR/dev"
mount --bind /dev/pts "$ROOT_DIR/dev/pts"
cp /etc/resolv.conf "$ROOT_DIR/etc/resolv.conf" 2>/dev/null || true
if [ ! -f "$ROOT_DIR/.multiscale-ready" ]; then
  chroot "$ROOT_DIR" bash -c "apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $PKGS"
  touch "$ROOT_DIR/.multiscale-ready"
fi
mkdir -p "$ROOT_DIR/work"
# a fresh copy of the tracked tree, so the host's venv and outputs stay out
rm -rf "$ROOT_DIR/work/multiscale" && mkdir -p "$ROOT_DIR/work/multiscale"
git -C "$PROJECT" ls-files -z --cached --others --exclude-standard | \
  (cd "$PROJECT" && xargs -0 cp --parents -t "$ROOT_DIR/work/multiscale")
if [ "${1:-}" = make ]; then
  echo "Debian $(cat "$ROOT_DIR/etc/debian_version") root ready; running $* there"
  chroot "$ROOT_DIR" bash -c "cd /work/multiscale && make setup && $*"
else
  echo "Debian $(cat "$ROOT_DIR/etc/debian_version") root ready; running the tests there"
  chroot "$ROOT_DIR" bash -c "cd /work/multiscale && make setup && .venv/bin/python -m pytest -q $*"
fi
