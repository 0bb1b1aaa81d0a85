#!/bin/bash
# One shard of a placed model bank per Slurm array task.
#
# Submit with ./submit-slurm.sh (array + dependent merge), or by hand:
#   jid=$(sbatch --parsable --array=0-$((K-1)) --export=ALL,K=$K deploy/cluster/bank-build.sbatch)
#   sbatch --dependency=afterok:$jid --export=ALL,K=$K deploy/cluster/bank-merge.sbatch
# K (the number of shards) must equal the array size: task i builds the map frames at
# positions i mod K of the lap (`--shard i/K`) into its own work folder on the shared file
# system, $OUT/shard-i.bank.work/. A task killed or preempted resumes where it stopped when it
# is requeued (finished models are kept).
#
# Settings (environment, with these defaults):
#   DATA     route recording (plain layout, or PETS with LAPS)    /shared/data/route
#   LAPS     lap spec for recordings without route.csv, or empty  (empty)
#   LAP      the mapping lap                                      1
#   N        frames per place, or `lap`                           10
#   PLACE    place definition: time, gist or mi                   time
#   ROUNDS   most mining rounds per model                         20
#   GENERIC  the generic model (warm start and fallback)          /shared/models/generic.model
#   OUT      output folder on the shared file system              /shared/banks/route-time-n10
#   K        number of shards (= the array size)                  8
# `placectl` must be on PATH (e.g. `module load placed`, or PATH=/opt/placed/bin:$PATH).
#
#SBATCH --job-name=placed-bank-build
#SBATCH --array=0-7
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --output=placed-bank-build-%A_%a.log
set -euo pipefail

DATA=${DATA:-/shared/data/route}
LAPS=${LAPS:-}
LAP=${LAP:-1}
N=${N:-10}
PLACE=${PLACE:-time}
ROUNDS=${ROUNDS:-20}
GENERIC=${GENERIC:-/shared/models/generic.model}
OUT=${OUT:-/shared/banks/route-time-n10}
K=${K:-8}
: "${SLURM_ARRAY_TASK_ID:?run as a Slurm array task (sbatch --array=0-$((K-1)))}"
# One rayon thread per allocated core.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-2}

mkdir -p "$OUT"
placectl bank build --data "$DATA" ${LAPS:+--laps "$LAPS"} --lap "$LAP" --n "$N" --place "$PLACE" --rounds "$ROUNDS" --generic "$GENERIC" --shard "$SLURM_ARRAY_TASK_ID/$K" --out "$OUT/shard-$SLURM_ARRAY_TASK_ID.bank"
touch "$OUT/shard-$SLURM_ARRAY_TASK_ID.done"
