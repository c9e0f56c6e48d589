#!/bin/bash
# Run one chaints study on a Slurm allocation: every MPI task takes cases from
# the queue (rank 0 also coordinates), then rank 0 writes <output>/<study>.nc.
#
#   sbatch slurm/sweep.sbatch studies/n_sweep.yaml [PETSc options, e.g. -ts_type arkimex]
#
# A rerun of the same command skips the cases already done (so this script can
# simply be resubmitted after a timeout); add --restart to recompute them.
# Size the job: cases run one per task (PETSc.COMM_SELF), so --ntasks up to the
# number of cases is useful; the longest case (NE = 400, n = 0) sets the floor.
#SBATCH --job-name=chaints-sweep
#SBATCH --ntasks=16
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=chaints-sweep-%j.out

set -euo pipefail
STUDY=${1:?usage: sbatch slurm/sweep.sbatch STUDY.yaml [PETSc options]}
shift

# --- environment: edit for your cluster ---------------------------------------
# Either the project's virtual environment (pip wheels of mpi4py/petsc4py/mpich):
#   source /path/to/chaints/.venv/bin/activate
# or the site's modules, with mpi4py and petsc4py built against the site MPI:
#   module load python/3.11 openmpi petsc
#   source ~/venvs/chaints/bin/activate
source "${CHAINTS_VENV:-$SLURM_SUBMIT_DIR/.venv}/bin/activate"
export OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
# ------------------------------------------------------------------------------

cd "$SLURM_SUBMIT_DIR"
# srun starts the MPI tasks (use --mpi=pmix or pmi2 as your site's MPI needs;
# with the mpich pip wheel, `mpiexec -n $SLURM_NTASKS` inside the job works too).
srun --ntasks="$SLURM_NTASKS" chaints sweep "$STUDY" --no-progress "$@"
