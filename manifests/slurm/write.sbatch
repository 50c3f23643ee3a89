#!/bin/bash
# egohafl write (+ optional upload): runs once every annotate task has succeeded.
#
#   jid=$(N=64 CONFIG=... OUT=... sbatch --parsable --array=0-63 --export=ALL manifests/slurm/annotate.sbatch)
#   N=64 CONFIG=... OUT=... [REPO=owner/name] sbatch --dependency=afterok:$jid --export=ALL manifests/slurm/write.sbatch
#
# write refuses (naming them) while some annotate tasks have not completed. With REPO set, the dataset
# is then uploaded to the Hub (HF_TOKEN from the environment, never printed).
#SBATCH --job-name=egohafl-write
#SBATCH --cpus-per-task=2
#SBATCH --output=egohafl-write-%j.log
set -euo pipefail
: "${CONFIG:?set CONFIG}" "${OUT:?set OUT}" "${N:?set N, the number of annotate tasks}"
EGOHAFL=${EGOHAFL:-egohafl}
"$EGOHAFL" write "$CONFIG" --of "$N" --output "$OUT" --threads "${SLURM_CPUS_PER_TASK:-1}"
if [ -n "${REPO:-}" ]; then
  "$EGOHAFL" upload "$OUT" --repo "$REPO"
fi
