#!/usr/bin/env bash
# A chair trial (or a fleet's replay) as a Slurm job array (issue 27): one
# array task per shard, each on its own cores, all writing into one shared
# folder; tools/batch/submit-slurm submits it with the merge after it.
#   sbatch --array=0-7 tools/batch/chair.sbatch trial config/trials/steep.toml --runs 100000 --out runs/steep-100k
# Runs from the repository's checkout on a shared filesystem, with the
# release binary built there once (cargo build --release -p chair), or the
# `chair` in $CHAIR. Resources per shard: a shard's memory hardly grows with
# its people (measured in docs/PERFORMANCE.md), its time does:
#SBATCH --job-name=chair-shard
#SBATCH --cpus-per-task=4
#SBATCH --mem-per-cpu=256M
#SBATCH --time=02:00:00
#SBATCH --output=runs/slurm/%x-%A_%a.out
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-.}"
export CHAIR="${CHAIR:-$PWD/target/release/chair}"
exec tools/batch/shard "$@"
