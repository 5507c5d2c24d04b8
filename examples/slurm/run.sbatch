#!/bin/bash
# A multiscale run as a Slurm batch job: the FEM on rank 0, one RVE worker per core on every node.
# Edit the account and the node count; submit from the project root:
#     sbatch examples/slurm/run.sbatch                        (cases/biaxial_smooth.toml)
#     CASE=cases/footing.toml RUN=runs/footing sbatch examples/slurm/run.sbatch
# Before the time limit Slurm warns every task (--signal); rank 0 then checkpoints the last
# converged step and stops (exit 3), and this script submits itself again to resume the run
# from that checkpoint, until the run is done. See docs/scaling.md.
#SBATCH --account=CHANGE_ME
#SBATCH --nodes=2
#SBATCH --exclusive
#SBATCH --time=24:00:00
#SBATCH --signal=USR1@300
#SBATCH --job-name=multiscale
#SBATCH --output=multiscale-%j.out
set -u
CASE=${CASE:-cases/biaxial_smooth.toml}
RUN=${RUN:-runs/$(basename "$CASE" .toml)-slurm}
# the run folder, the case and the packings must be on a file system every node sees
cd "${SLURM_SUBMIT_DIR:-.}"
if [ -f "$RUN/case.toml" ]; then what=(--resume "$RUN"); else what=(--out "$RUN"); fi
# one task per core; Debian's Open MPI starts under srun through PMIx. Across nodes the driver
# listens on the interface Open MPI's TCP transport is given (or MULTISCALE_INTERFACE), nowhere else
srun --mpi=pmix --ntasks-per-node="${SLURM_CPUS_ON_NODE:-1}" .venv/bin/python -m multiscale run "$CASE" "${what[@]}"
code=$?
if [ "$code" = 3 ]; then  # stopped at the warning: go on in a new job (the same script and settings)
    echo "checkpointed before the time limit; resubmitting to resume $RUN"
    sbatch --export=ALL,CASE="$CASE",RUN="$RUN" "$0"
    exit 0
fi
exit "$code"
