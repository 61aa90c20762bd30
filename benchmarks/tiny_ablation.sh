#!/bin/bash
# The decoder's additions one at a time (docs/training.md, "Why it did not learn"): tiny, 200 steps,
# two runs at a time, into runs/abl/:
#   bash benchmarks/tiny_ablation.sh [TOKENS]      (default data/tokens, as make data writes it)
#   python benchmarks/training_table.py runs/abl/a0-paper runs/abl/a*
set -euo pipefail
cd "$(dirname "$0")/.."
TOKENS=${1:-data/tokens}
mkdir -p runs/abl
P="seamcraft pretrain --config configs/tiny.toml --data $TOKENS"
PAPER="model.decoder.rope=false model.decoder.coord_freqs=0 model.decoder.tie_head=false model.decoder.lookup=false train.lr=1e-3 train.min_lr=1e-4 data.topology_points=512"
run() { name=$1; shift; /usr/bin/time -f "$name %e s" .venv/bin/$P -o runs/abl/$name "$@" > runs/abl/$name.log 2>&1; }
run a0-paper $PAPER &
run a1-coord-tie $PAPER model.decoder.coord_freqs=10 model.decoder.tie_head=true &
wait
run a2-rope $PAPER model.decoder.coord_freqs=10 model.decoder.tie_head=true model.decoder.rope=true &
run a3-lr3e-3 $PAPER model.decoder.coord_freqs=10 model.decoder.tie_head=true model.decoder.rope=true train.lr=3e-3 train.min_lr=3e-4 &
wait
run a4-lookup data.topology_points=512 &
run a5-tiny &
wait
run a6-vertex-softmax train.vertex_softmax=true &
run a7-frozen-Eg model.geometry_encoder_from='"runs/abl/a5-tiny"' model.freeze_geometry_encoder=true train.seed=1 &
wait
run a8-seed1 train.seed=1 &
wait
