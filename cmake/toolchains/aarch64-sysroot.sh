#!/usr/bin/env bash
# cmake/toolchains/aarch64-sysroot.sh DIR — makes an arm64 (aarch64) sysroot for the cross build
# from Debian 12's own arm64 packages: the libraries the library, the tool and the C tests link
# (PoCL, ocl-icd, libpng, zlib, FLANN, cmocka) with everything they depend on, down to libc.
#
# Nothing on the host changes: apt runs on a private state directory (DIR.apt) with the host's
# package sources and keys, resolves the dependencies for an empty arm64 system, downloads the
# .debs, and `dpkg -x` unpacks each into DIR; no package is installed, no architecture is added
# to the host's dpkg (installing the arm64 PoCL or FLANN there would remove amd64 packages).
# Needs no root. A second run with the same package list reuses DIR.
#
# It also writes DIR/etc/OpenCL/vendors-host/pocl.icd, an ICD file that names the sysroot's
# libpocl.so by its path on the host: ocl-icd under qemu-aarch64 -L DIR opens the library by
# that absolute name (point OCL_ICD_VENDORS at the folder; cmake/toolchains/aarch64-linux-gnu.cmake
# does so for the tests).
#
# PoCL links each kernel it compiles through the clang driver, which runs the first
# `aarch64-unknown-linux-gnu-ld` on PATH (else `ld`). A program the emulated process starts runs
# on the host as it is, so DIR/host-bin/aarch64-unknown-linux-gnu-ld is a host script that runs
# the cross linker (aarch64-linux-gnu-ld, crossbuild-essential-arm64) with the sysroot and the
# cross compiler's libgcc; the tests put DIR/host-bin first on PATH
# (cmake/toolchains/aarch64-linux-gnu.cmake).
set -euo pipefail
[ $# -eq 1 ] || { echo "usage: $0 DIR" >&2; exit 2; }
out=$(realpath -m "$1")
apt_root="$out.apt"

PACKAGES="libc6-dev libpocl2 pocl-opencl-icd ocl-icd-libopencl1 ocl-icd-opencl-dev opencl-c-headers
  libpng-dev zlib1g-dev libflann-dev libcmocka-dev libeigen3-dev"
stamp="$out/.packages"
layout="$PACKAGES
layout 2: host-bin linker"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$layout" ]; then
  echo "aarch64-sysroot: $out is up to date"
  exit 0
fi

mkdir -p "$apt_root/etc/apt/sources.list.d" "$apt_root/etc/apt/preferences.d" \
  "$apt_root/var/lib/apt/lists/partial" "$apt_root/var/cache/apt/archives/partial" "$apt_root/var/lib/dpkg"
: > "$apt_root/var/lib/dpkg/status"
# the host's enabled sources (deb822 .sources and one-line .list files)
rm -f "$apt_root/etc/apt/sources.list.d/"*
[ -f /etc/apt/sources.list ] && cp /etc/apt/sources.list "$apt_root/etc/apt/sources.list"
for f in /etc/apt/sources.list.d/*.sources /etc/apt/sources.list.d/*.list; do
  [ -f "$f" ] && cp "$f" "$apt_root/etc/apt/sources.list.d/"
done
apt_opts=(-o "Dir=$apt_root" -o "Dir::State::status=$apt_root/var/lib/dpkg/status"
  -o "Dir::Etc::TrustedParts=/etc/apt/trusted.gpg.d" -o "Dir::Etc::Trusted=/etc/apt/trusted.gpg"
  -o APT::Architecture=arm64 -o APT::Architectures::=arm64 -o Debug::NoLocking=1
  -o APT::Install-Recommends=0 -o APT::Sandbox::User=)
apt-get "${apt_opts[@]}" -qq update
# shellcheck disable=SC2086
apt-get "${apt_opts[@]}" -qq -y --download-only install $PACKAGES >/dev/null

rm -rf "$out"
mkdir -p "$out"
n=0
for deb in "$apt_root"/var/cache/apt/archives/*.deb; do
  dpkg-deb -x "$deb" "$out"
  n=$((n + 1))
done
# Absolute symbolic links inside the packages point into the host's /: make them relative to DIR.
while IFS= read -r -d '' l; do
  t=$(readlink "$l")
  case "$t" in /*) ln -sfn "$(realpath -m --relative-to="$(dirname "$l")" "$out$t")" "$l" ;; esac
done < <(find "$out" -type l -print0)

pocl=$(find "$out" -name 'libpocl.so.2*' -type f | head -n 1)
[ -n "$pocl" ] || { echo "aarch64-sysroot: libpocl.so not found in $out" >&2; exit 1; }
mkdir -p "$out/etc/OpenCL/vendors-host"
echo "$pocl" > "$out/etc/OpenCL/vendors-host/pocl.icd"
cross_ld=$(command -v aarch64-linux-gnu-ld) && libgcc=$(aarch64-linux-gnu-gcc -print-libgcc-file-name) ||
  { echo "aarch64-sysroot: no cross toolchain (apt-get install crossbuild-essential-arm64)" >&2; exit 1; }
mkdir -p "$out/host-bin"
{
  echo '#!/bin/sh'
  echo '# the kernel linker of the arm64 PoCL under qemu-aarch64 (made by aarch64-sysroot.sh)'
  printf 'exec "%s" --sysroot="%s" -L"%s" -L"%s" -L"%s" "$@"\n' "$cross_ld" "$out" "$(dirname "$libgcc")" \
    "$out/lib/aarch64-linux-gnu" "$out/usr/lib/aarch64-linux-gnu"
} > "$out/host-bin/aarch64-unknown-linux-gnu-ld.new"
chmod +x "$out/host-bin/aarch64-unknown-linux-gnu-ld.new"
mv -f "$out/host-bin/aarch64-unknown-linux-gnu-ld.new" "$out/host-bin/aarch64-unknown-linux-gnu-ld"
echo "$layout" > "$stamp"
echo "aarch64-sysroot: $n packages unpacked into $out ($(du -sh "$out" | cut -f1))"
