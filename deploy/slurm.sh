#!/usr/bin/env bash
# Slurm batch script: one host rank plus one renderer per task.
#
#   sbatch --nodes=3 --ntasks=9 deploy/slurm.sh VOLUME [serve options...]
#
# The first task (rank 0) is the host; it binds BIND (default
# tcp://0.0.0.0:5555) on the first node of the allocation. Connect through an
# ssh tunnel to that node (docs/deploy.md). srun starts the ranks with
# --mpi=pmi2, the process-manager interface the mpich wheel speaks, whatever
# the site's MpiDefault is; SLURM_MPI_TYPE, when set, picks another (pmix for
# an MPI built against PMIx). Set LAUNCHER=mpiexec to use MPICH's mpiexec
# instead of srun.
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
port=${bind##*:}
export LP_NUM_THREADS=${LP_NUM_THREADS:-${SLURM_CPUS_PER_TASK:-1}}
head=$(scontrol show hostnames "${SLURM_JOB_NODELIST:-localhost}" | head -n 1)
echo "npr-cluster: host rank on $head, service at $bind" >&2
echo "npr-cluster: from your machine: ssh -N -L $port:$head:$port LOGIN-NODE" >&2

if [ "${LAUNCHER:-srun}" = "mpiexec" ]; then
    mpiexec=${MPIEXEC:-$(dirname "$python")/mpiexec}
    exec "$mpiexec" -n "${SLURM_NTASKS:-2}" "$python" -m cluster.cli serve "$volume" \
        --bind "$bind" "$@"
fi

# srun's MPI plugin: the site's default may be none, under which every task
# is an MPI world of its own. SLURM_MPI_TYPE (srun reads it too) wins when set.
mpi_type=${SLURM_MPI_TYPE:-}
if [ -z "$mpi_type" ]; then
    plugins=$(srun --mpi=list 2>&1 || true)
    if grep -qw pmi2 <<<"$plugins"; then
        mpi_type=pmi2
    else
        echo "npr-cluster: this srun has no pmi2 plugin (srun --mpi=list);" \
            "set SLURM_MPI_TYPE to a PMI this MPI speaks, or LAUNCHER=mpiexec" >&2
    fi
fi
srun=(srun --kill-on-bad-exit=1)
if [ -n "$mpi_type" ]; then
    srun+=(--mpi="$mpi_type")
fi
echo "npr-cluster: starting the ranks with ${srun[*]}" >&2
exec "${srun[@]}" "$python" -m cluster.cli serve "$volume" --bind "$bind" "$@"
