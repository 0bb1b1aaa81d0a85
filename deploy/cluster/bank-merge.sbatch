#!/bin/bash
# Joins the K shards built by bank-build.sbatch into one bank: $OUT/bank.bank.
# Submitted by ./submit-slurm.sh with --dependency=afterok on the whole array, so it runs only
# when every shard succeeded. Same settings (environment) as bank-build.sbatch.
#
#SBATCH --job-name=placed-bank-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --time=00:30:00
#SBATCH --output=placed-bank-merge-%j.log
set -euo pipefail

DATA=${DATA:-/shared/data/route}
LAPS=${LAPS:-}
LAP=${LAP:-1}
N=${N:-10}
PLACE=${PLACE:-time}
GENERIC=${GENERIC:-/shared/models/generic.model}
OUT=${OUT:-/shared/banks/route-time-n10}
K=${K:-8}

FROM=()
for ((i = 0; i < K; i++)); do
  test -e "$OUT/shard-$i.done" || { echo "shard $i/$K has not finished ($OUT/shard-$i.done missing)" >&2; exit 1; }
  FROM+=(--from "$OUT/shard-$i.bank.work")
done
placectl bank merge --data "$DATA" ${LAPS:+--laps "$LAPS"} --lap "$LAP" --generic "$GENERIC" --place "$PLACE-n$N" "${FROM[@]}" --out "$OUT/bank.bank"
placectl bank verify "$OUT/bank.bank"
