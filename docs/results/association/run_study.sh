#!/bin/sh
# Issue 18's association study (docs/results/association.md), from the project root with the
# virtual environment's cooptrack on PATH. About 45 minutes on a 2-core machine.
set -e
D=docs/results/association
M=independent,cooperative,custody
cooptrack experiment --runs 100 --methods $M --jobs 2 --no-figures --out $D/default
for case in known01 none01; do
  cooptrack experiment --scenario $D/$case/scenario.toml --runs 100 --methods $M --jobs 2 --no-figures --out $D/$case
done
for case in known1 none0 none1; do
  cooptrack experiment --scenario $D/$case/scenario.toml --runs 30 --methods $M --jobs 2 --no-figures --out $D/$case
done
cooptrack experiment --scenario $D/none01_jpda/scenario.toml --runs 30 --methods cooperative --jobs 2 --no-figures --out $D/none01_jpda
python -m bench.false_tracks 20 2 > $D/false_tracks_default.txt
python -m bench.false_tracks 20 2 $D/none01/scenario.toml > $D/false_tracks_none01.txt
