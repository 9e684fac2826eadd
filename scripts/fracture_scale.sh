#!/bin/sh
# The fracture-scale study of #19 item 4 (a study, never a fit): the eigenerosion ball fixed at
# eps = 0.9 mm at every level (the shipped cases; the campaign's convergence runs) against
# eps = 3 plate spacings (the eps/h -> infinity sequence's first members at the levels we have:
# 1.35, 0.9, 0.6 mm at the coarse, medium and fine plate spacings 0.45, 0.3, 0.2 mm; the medium
# level is the same run in both). 1.27 mm at 300 m/s: residual velocity, plug mass and the
# gauge-pin area; the ballistic limit by bisection at the coarse level. Resumable like the
# campaign; run after (or beside) scripts/validation.sh, which it reuses.
set -eu
cd "$(dirname "$0")/.."
OUT=out/validation
BIN=$OUT/otm-var
[ -x "$BIN" ] || { echo "run sh scripts/validation.sh first (it copies the solver to $BIN)"; exit 1; }
mkdir -p "$OUT/fracture-scale"
CASE=cases/ballistics/quarter-1.27mm.toml
for run in coarse:1.35e-3 fine:0.6e-3; do
  level=${run%%:*}; eps=${run#*:}
  dir=$OUT/fracture-scale/eps-3h-$level
  # Done unless interrupted; a run killed without warning resumes from its wall-clock checkpoint.
  if [ -f "$dir/summary.toml" ] && ! grep -q '^status = "interrupted"' "$dir/summary.toml"; then continue; fi
  if [ -f "$dir/checkpoint/state.bin" ]; then
    $BIN resume "$dir" --threads 1 --quiet --checkpoint-every 600
  else
    $BIN run $CASE --level "$level" --set "bodies.projectile.velocity=[0,0,-300]" \
      --set "fracture.epsilon=$eps" --keep-going --threads 1 --out "$dir" --force --quiet --checkpoint-every 600
  fi
done
$BIN ballistic-limit $CASE --level coarse --range 100:400 --tolerance 5 --jobs 1 --threads 1 --keep-going \
  --set "fracture.epsilon=1.35e-3" --out "$OUT/fracture-scale/limit-eps-3h-coarse" --quiet \
  > "$OUT/fracture-scale/limit-eps-3h-coarse.txt"
