#!/usr/bin/env bash
# Seek and census where looking decides (docs/active.md "Seek and census"; results/cluttered/). The cluttered
# split seen from the pose lattice, the scene model fine-tuned for it (configs/cpu-small-cluttered.yaml), its
# listing threshold chosen on val, the learned view scorers (train-greedy, seek and census: DAgger on the frozen
# model, each round scored on val), then the test parts read once: the standard seed and a fresh base seed. About
# 3 hours on 2 cores: data 40 minutes, the scene model 30, the seek policy 45 and the census one 20 (run side by
# side, 60), the evaluations 40. Runs and parts that exist resume.
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/activescene
for part in val:2000 train:2000 test:1000; do
    $A generate --out data/cluttered --split cluttered --part "${part%%:*}" --scenes "${part##*:}" --resolution 64 \
        --workers 2 --quiet
done
$A generate --out data/cluttered-seed7 --split cluttered --part test --scenes 1000 --resolution 64 --seed 7 \
    --workers 2 --quiet

RUN=runs/cpu-small-cluttered
if [ -d "$RUN/checkpoint" ]; then $A train --resume "$RUN" --quiet; else
    $A train --config configs/cpu-small-cluttered.yaml --out "$RUN" --quiet; fi
$A calibrate "$RUN" --data data/cluttered/cluttered/val --max-scenes 300 --write --quiet   # 0.3
TRAIN=data/cluttered/cluttered/train VAL=data/cluttered/cluttered/val
$A train-greedy "$RUN" --data $TRAIN --val $VAL --quiet
$A train-greedy "$RUN" --task census --rounds 3 --scenes 800 --episodes 1500 --val-episodes 300 \
    --data $TRAIN --val $VAL --quiet
P=results/cluttered/cpu-small-cluttered
.venv/bin/python scripts/seek_probe.py "$RUN" --data $VAL --episodes 200 --out $P/seek-probe.json | tail -7 \
    > $P/seek-probe.md
.venv/bin/python scripts/seek_probe.py "$RUN" --data $VAL --episodes 200 --list-threshold 0.5 \
    --out $P/seek-probe-0.5.json | tail -7 > $P/seek-probe-0.5.md
R=results/cluttered/cpu-small-seek
$A evaluate-active "$RUN" --data $VAL --task census --episodes 300 --quiet \
    --policies random frontier info-gain oracle-reader --out $R/val-census-baselines

for task in seek census; do
    $A evaluate-active "$RUN" --data data/cluttered/cluttered/test --task $task --episodes 1000 --quiet \
        --out results/cluttered/cpu-small-seek/test-$task
    $A evaluate-active "$RUN" --data data/cluttered-seed7/cluttered/test --task $task --episodes 1000 --quiet \
        --out results/cluttered/cpu-small-seek/test-seed7-$task
done
for part in cluttered/cluttered:test cluttered-seed7/cluttered:test-seed7; do  # the gate's open-loop plan
    $A evaluate-active "$RUN" --data data/${part%%:*}/test --task seek --episodes 1000 --quiet \
        --policies greedy plan:back,back,left --reference plan:back,back,left --out $R/${part##*:}-seek-open-loop
done
for part in test test-seed7; do  # docs/active.md's "greedy minus it" columns: every policy against greedy, paired
    .venv/bin/python scripts/active_paired.py $R/$part-seek $R/$part-seek-open-loop --reference greedy \
        --out $R/paired-$part-seek.md > /dev/null
    .venv/bin/python scripts/active_paired.py $R/$part-census --reference greedy --out $R/paired-$part-census.md \
        > /dev/null
done
$A evaluate "$RUN" --data data/cluttered/cluttered/test --out results/cluttered/cpu-small-seek/test --quiet
$A bundle "$RUN" --name cpu-small-seek --evaluation results/cluttered/cpu-small-seek/test/tables.md \
    --command "scripts/reproduce_seek.sh" --force
