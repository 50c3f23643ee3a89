#!/bin/bash
# egohafl annotate: one Slurm array task per 1/N of the videos, all into one shared work directory.
#
#   N=64 CONFIG=/path/build.toml OUT=/shared/egohafl \
#     sbatch --array=0-$((N-1)) --export=ALL manifests/slurm/annotate.sbatch
#
# Resubmit failed indices with the SAME N (a resubmitted task cannot derive N from Slurm):
#   N=64 CONFIG=... OUT=... sbatch --array=5,17 --export=ALL manifests/slurm/annotate.sbatch
#
# Environment: CONFIG, OUT, N (required); EGOHAFL (the binary, default: egohafl on PATH);
# THREADS (default: the CPUs Slurm gave the task); ORT_DYLIB_PATH (the ONNX Runtime library).
#SBATCH --job-name=egohafl-annotate
#SBATCH --cpus-per-task=2
#SBATCH --output=egohafl-annotate-%A_%a.log
set -euo pipefail
: "${CONFIG:?set CONFIG}" "${OUT:?set OUT}" "${N:?set N, the number of annotate tasks}"
EGOHAFL=${EGOHAFL:-egohafl}
THREADS=${THREADS:-${SLURM_CPUS_PER_TASK:-1}}
exec "$EGOHAFL" annotate "$CONFIG" --shard "$SLURM_ARRAY_TASK_ID" --of "$N" --output "$OUT" --threads "$THREADS"
