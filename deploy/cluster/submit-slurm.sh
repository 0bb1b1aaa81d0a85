#!/bin/bash
# Submits the K shard builds as one Slurm array and the merge as a job that depends on all of
# them (afterok). Settings are passed through the environment (see bank-build.sbatch), e.g.
#   K=16 DATA=/shared/data/pets09-s2l1 LAPS=1-397,398-795 OUT=/shared/banks/pets-time-n10 \
#     deploy/cluster/submit-slurm.sh
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
K=${K:-8}
jid=$(sbatch --parsable --array=0-$((K - 1)) --export=ALL,K="$K" "$here/bank-build.sbatch")
sbatch --dependency=afterok:"${jid%%;*}" --export=ALL,K="$K" "$here/bank-merge.sbatch"
echo "array job $jid: $K shards; the merge runs when all succeed"
