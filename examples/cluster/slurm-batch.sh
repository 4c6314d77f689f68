#!/bin/bash
# Render a cohort as a Slurm job array: each array task renders one shard of
# the cases table, so no coordinator is needed. Submit from the repository
# root (or change the paths):
#
#   sbatch --array=1-16 examples/cluster/slurm-batch.sh
#
# Task I renders rows I, I+16, I+32, … and writes its own report
# (cohort-out/report.shard-I-of-16.jsonl). A task that is preempted or fails
# can simply be resubmitted: rows whose image is newer than their inputs are
# skipped. `cat cohort-out/report.shard-*.jsonl` gives the whole report.
#SBATCH --job-name=volgraph-cohort
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=01:00:00
#SBATCH --output=slurm-%A_%a.log
set -euo pipefail
: "${SLURM_ARRAY_TASK_ID:?run me with sbatch --array=1-N}"
: "${SLURM_ARRAY_TASK_COUNT:?run me with sbatch --array=1-N}"
mkdir -p cohort-out
exec volgraph batch examples/cohort/template.toml \
    --cases examples/cohort/cases.csv \
    --out cohort-out \
    --shard "${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}"
