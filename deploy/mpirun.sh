#!/usr/bin/env bash
# Start the service across the machines of a hostfile with MPICH's mpiexec.
#
#   deploy/mpirun.sh HOSTFILE WORKERS VOLUME [extra serve options...]
#
# Environment: PYTHON (default: python3 on PATH, the same path on every
# machine), MPIEXEC (default: the mpiexec beside PYTHON), BIND (default
# tcp://0.0.0.0:5555: reachable from other machines, so CURVE keys or
# --insecure are required; see docs/deploy.md), LP_NUM_THREADS (default:
# the cores of this machine divided by the workers on it).
set -euo pipefail

if [ "$#" -lt 3 ]; then
    echo "usage: $0 HOSTFILE WORKERS VOLUME [serve options...]" >&2
    exit 2
fi
hostfile=$1
workers=$2
volume=$3
shift 3

if [ ! -r "$hostfile" ]; then
    echo "$0: hostfile '$hostfile' not readable" >&2
    exit 2
fi
case "$workers" in
    '' | *[!0-9]*)
        echo "$0: WORKERS must be a positive integer, got '$workers'" >&2
        exit 2
        ;;
esac
if [ "$workers" -lt 1 ]; then
    echo "$0: WORKERS must be at least 1" >&2
    exit 2
fi

python=${PYTHON:-$(command -v python3)}
mpiexec=${MPIEXEC:-$(dirname "$python")/mpiexec}
bind=${BIND:-tcp://0.0.0.0:5555}
cores=$(nproc)
threads=${LP_NUM_THREADS:-$(( cores / workers > 0 ? cores / workers : 1 ))}

echo "starting $((workers + 1)) ranks from $hostfile, service at $bind" >&2
exec "$mpiexec" -f "$hostfile" -n "$((workers + 1))" \
    -genv LP_NUM_THREADS "$threads" \
    "$python" -m cluster.cli serve "$volume" --bind "$bind" "$@"
