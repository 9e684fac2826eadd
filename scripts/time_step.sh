#!/bin/sh
# The time-step study: the residual velocity, plug, gauge-pin area and erosion of 1.27 mm at
# 300 m/s against the cases' cfl factor (0.3, on the points' spacing: METHOD 4's bound with
# l_p = the spacing, the nodal Gershgorin bound below it): coarse at 0.15, 0.225, 0.3, 0.45 and
# 0.6; another level at 0.15, against its campaign's sweep run at 300 m/s (cfl 0.3). A study of
# the method's convergence in the step, never a fit. Its solver's commit is in
# time-step/commit.txt; it resumes like the campaign.
#   sh scripts/time_step.sh               # coarse, into out/validation/time-step
#   LEVEL=medium sh scripts/time_step.sh  # into out/validation-medium/time-step
set -eu
cd "$(dirname "$0")/.."
LEVEL=${LEVEL:-coarse}
if [ "$LEVEL" = coarse ]; then OUT=out/validation; CFLS=${CFLS:-"0.15 0.225 0.3 0.45 0.6"}; else OUT=out/validation-$LEVEL; CFLS=${CFLS:-0.15}; fi
mkdir -p "$OUT/time-step"
if [ "$LEVEL" = coarse ]; then
  # Self-contained (its own cfl 0.3 run): its own copy of the solver.
  BIN=$OUT/time-step/otm-var
  if [ ! -x "$BIN" ]; then
    cargo build --release --quiet
    cp target/release/otm-var "$BIN"
    git rev-parse --short HEAD > "$OUT/time-step/commit.txt" 2>/dev/null || true
  fi
else
  # Against the campaign's sweep run at 300 m/s: the campaign's solver.
  BIN=$OUT/otm-var
  [ -x "$BIN" ] || { echo "run LEVEL=$LEVEL sh scripts/validation.sh first (it copies the solver to $BIN)"; exit 1; }
  tail -n 1 "$OUT/commits.txt" > "$OUT/time-step/commit.txt"
fi
run() {
  dir=$OUT/time-step/cfl-$1
  # Done unless interrupted; a run killed without warning resumes from its wall-clock checkpoint.
  if [ -f "$dir/summary.toml" ] && ! grep -q '^status = "interrupted"' "$dir/summary.toml"; then return; fi
  if [ -f "$dir/checkpoint/state.bin" ]; then
    $BIN resume "$dir" --threads 1 --quiet --checkpoint-every 600
  else
    $BIN run cases/ballistics/quarter-1.27mm.toml --level "$LEVEL" --set "bodies.projectile.velocity=[0,0,-300]" \
      --set "solver.cfl=$1" --keep-going --threads 1 --out "$dir" --force --quiet --checkpoint-every 600
  fi
}
# Two runs at a time, one thread each.
set -- $CFLS
while [ $# -gt 0 ]; do
  run "$1" & first=$!
  if [ $# -gt 1 ]; then run "$2"; shift; fi
  wait "$first"
  shift
done
