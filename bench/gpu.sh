#!/usr/bin/env bash
# GPU benchmark: render builtin:phantom@512 at 512^2 with one and two sets,
# P = 1 and P = 4 workers sharing the GPU, under mpiexec; fps and the stage
# breakdown as JSON (default bench/results/gpu.json), with GL_RENDERER.
#
# Self-contained: on a machine without internet, put the wheels of the
# project's dependencies (and of npr-cluster itself, or run from a checkout)
# in a folder and pass --wheels DIR (default: .whl beside the checkout's
# root, when present); they are installed with pip --no-index --target.
# Works on llvmpipe too (that is how it is tested).
#
# usage: bench/gpu.sh [--size N] [--image N] [--frames N] [--workers 1,4]
#                     [--brick N] [--out PATH] [--wheels DIR] [--python PY]
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/.." && pwd)
size=512
image=512
frames=8
workers=1,4
brick=256
out=bench/results/gpu.json
wheels=""
python=""

usage() {
    sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'
}

need() {
    if [ "$#" -lt 2 ] || [ -z "$2" ]; then
        echo "gpu.sh: $1 needs a value" >&2
        exit 2
    fi
}

while [ "$#" -gt 0 ]; do
    case "$1" in
        --size) need "$@"; size=$2; shift 2 ;;
        --image) need "$@"; image=$2; shift 2 ;;
        --frames) need "$@"; frames=$2; shift 2 ;;
        --workers) need "$@"; workers=$2; shift 2 ;;
        --brick) need "$@"; brick=$2; shift 2 ;;
        --out) need "$@"; out=$2; shift 2 ;;
        --wheels) need "$@"; wheels=$2; shift 2 ;;
        --python) need "$@"; python=$2; shift 2 ;;
        -h | --help) usage; exit 0 ;;
        *) echo "gpu.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
    esac
done

for value in "$size" "$image" "$frames" "$brick"; do
    case "$value" in
        '' | *[!0-9]*) echo "gpu.sh: expected a whole number, got '$value'" >&2; exit 2 ;;
    esac
done

# The output path is taken relative to where the script was called from.
case "$out" in
    /*) ;;
    *) out="$PWD/$out" ;;
esac

if [ -z "$python" ]; then
    if [ -x "$root/.venv/bin/python" ]; then
        python="$root/.venv/bin/python"
    else
        python=python3
    fi
fi
if [ -z "$wheels" ] && [ -d "$root/.whl" ]; then
    wheels="$root/.whl"
fi

if [ -n "$wheels" ]; then
    if [ ! -d "$wheels" ]; then
        echo "gpu.sh: --wheels folder '$wheels' not found" >&2
        exit 2
    fi
    site="${NPR_GPU_SITE:-${TMPDIR:-/tmp}/npr-cluster-site}"
    echo "gpu.sh: installing wheels from $wheels into $site" >&2
    "$python" -m pip install -q --no-index --find-links "$wheels" --no-cache-dir \
        --upgrade --target "$site" "$wheels"/*.whl
    export PYTHONPATH="$site:$root${PYTHONPATH:+:$PYTHONPATH}"
    export PATH="$site/bin:$PATH" # the mpich wheel's mpiexec
else
    export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
fi

cd "$root"
exec "$python" -m cluster.bench.gpu --size "$size" --image "$image" --frames "$frames" \
    --workers "$workers" --brick "$brick" --out "$out"
