#!/bin/sh
# build_progressive_x.sh — builds Progressive-X's Python binding (pyprogressivex), the solver the
# official CheckerPose code uses for LM-O / YCB-V, as a peer for pnp_bench.py. It is a benchmark
# peer only, not a dependency of checkerpose; CI does not run this script.
#
# Usage: tests/bench/build_progressive_x.sh BUILD_DIR [SOURCE_DIR] [PYTHON] [JOBS]
#   BUILD_DIR   where to configure and build (created); the module lands there
#   SOURCE_DIR  a progressive-x checkout with its graph-cut-ransac submodule; empty or absent:
#               `git clone --recursive https://github.com/danini/progressive-x BUILD_DIR/src`
#   PYTHON      the interpreter that will import the module (default: python3); it must match
#               the one that runs pnp_bench.py (same minor version)
#   JOBS        parallel compile jobs (default 2)
#
# Needs a C++17 compiler, CMake >= 3.5, Eigen 3, OpenCV (C++ dev package), gflags, glog,
# OpenMP and pybind11 (Debian/Ubuntu: apt-get install libeigen3-dev libopencv-dev
# libgflags-dev libgoogle-glog-dev pybind11-dev; or `PYTHON -m pip install pybind11` in a
# virtual environment of its own, which this script then finds). Prints the module's directory
# last: pass it to pnp_bench.py as --progressive-x.
set -eu

if [ $# -lt 1 ]; then
    sed -n '2,18p' "$0"
    exit 2
fi
build=$1
src=${2:-}
py=${3:-python3}
jobs=${4:-2}

mkdir -p "$build"
build=$(cd "$build" && pwd)
if [ -z "$src" ]; then
    src=$build/src
    if [ ! -d "$src/.git" ]; then
        git clone --recursive https://github.com/danini/progressive-x "$src"
    fi
fi
src=$(cd "$src" && pwd)
if [ ! -f "$src/graph-cut-ransac/src/pygcransac/include/GCRANSAC.h" ]; then
    echo "build_progressive_x.sh: $src/graph-cut-ransac is empty;" \
        "run git submodule update --init there" >&2
    exit 1
fi

# pybind11 from pip, if the interpreter has it; otherwise CMake's default search (pybind11-dev).
pb_dir=$("$py" -c 'import pybind11; print(pybind11.get_cmake_dir())' 2>/dev/null || true)
set -- -DCMAKE_BUILD_TYPE=Release -DCREATE_SAMPLE_PROJECT=OFF \
    -DPYTHON_EXECUTABLE="$(command -v "$py")" -DPython_EXECUTABLE="$(command -v "$py")"
if [ -n "$pb_dir" ]; then
    set -- "$@" -Dpybind11_DIR="$pb_dir"
fi

start=$(date +%s)
cmake -S "$src" -B "$build/cmake" "$@"
cmake --build "$build/cmake" --target pyprogressivex -j "$jobs"
end=$(date +%s)

mod=$(find "$build/cmake" -maxdepth 1 -name 'pyprogressivex*.so' | head -n 1)
if [ -z "$mod" ]; then
    echo "build_progressive_x.sh: no pyprogressivex module in $build/cmake" >&2
    exit 1
fi
PYTHONPATH=$build/cmake "$py" -c 'import pyprogressivex' || {
    echo "build_progressive_x.sh: $mod does not import with $py" >&2
    exit 1
}
echo "built in $((end - start)) s: $mod"
echo "$build/cmake"
