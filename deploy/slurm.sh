#!/usr/bin/env bash
# Slurm batch script: one host rank plus one renderer per task.
#
#   sbatch --nodes=3 --ntasks=9 deploy/slurm.sh VOLUME [serve options...]
#
# The first task (rank 0) is the host; it binds BIND (default
# tcp://0.0.0.0:5555) on the first node of the allocation. Connect through an
# ssh tunnel to that node (docs/deploy.md). Set LAUNCHER=mpiexec to use
# MPICH's mpiexec instead of srun (with Slurm's PMI support either works).
#SBATCH --job-name=npr-cluster
#SBATCH --ntasks=5
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
#SBATCH --output=npr-cluster-%j.log
set -euo pipefail

if [ "$#" -lt 1 ]; then
    echo "usage: sbatch $0 VOLUME [serve options...]" >&2
    exit 2
fi
volume=$1
shift

python=${PYTHON:-$(command -v python3)}
bind=${BIND:-tcp://0.0.0.0:5555}
export LP_NUM_THREADS=${LP_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
head=$(scontrol show hostnames "${SLURM_JOB_NODELIST:-localhost}" | head -n 1)
echo "npr-cluster: host rank on $head, service at $bind" >&2
echo "npr-cluster: from your machine: ssh -N -L 5555:$head:5555 LOGIN-NODE" >&2

if [ "${LAUNCHER:-srun}" = "mpiexec" ]; then
    mpiexec=${MPIEXEC:-$(dirname "$python")/mpiexec}
    exec "$mpiexec" -n "${SLURM_NTASKS:-2}" "$python" -m cluster.cli serve "$volume" \
        --bind "$bind" "$@"
fi
exec srun --kill-on-bad-exit=1 "$python" -m cluster.cli serve "$volume" --bind "$bind" "$@"
