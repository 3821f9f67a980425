#!/usr/bin/env bash
# Runs `depthfuse` as one rank of a SLURM job step: maps SLURM's task variables onto the
# torchrun launch environment that `depthfuse train` reads (docs/distributed.md).
#
#   srun --nodes 2 --ntasks-per-node 4 --gpus-per-node 4 \
#       scripts/srun_depthfuse.sh train --data DATA --out RUN --device cuda --batch 8
set -euo pipefail
export RANK="$SLURM_PROCID"
export WORLD_SIZE="$SLURM_NTASKS"
export LOCAL_RANK="$SLURM_LOCALID"
# Rank 0's store: the job's first node (override MASTER_ADDR / MASTER_PORT to choose).
export MASTER_ADDR="${MASTER_ADDR:-$(scontrol show hostnames "$SLURM_JOB_NODELIST" | head -n 1)}"
export MASTER_PORT="${MASTER_PORT:-29500}"
exec "${DEPTHFUSE:-depthfuse}" "$@"
