#!/bin/sh
# Regenerate docs/VALIDATION.md: run the campaign commands (coarse quarter models unless told
# otherwise), then write the tables and copy the figures. Runs already finished in out/validation
# are not redone (every campaign command resumes), so this can be interrupted and restarted.
#   sh scripts/validation.sh            # everything (about two hours on two cores)
#   LEVEL=medium sh scripts/validation.sh   # into out/validation-medium, docs/VALIDATION-medium.md
# The campaign runs a copy of the binary, so that rebuilding during the campaign cannot mix
# two versions of the solver in one table. Each level has its own output directory and report
# (a campaign refuses a run directory that holds another level's run).
set -eu
cd "$(dirname "$0")/.."
LEVEL=${LEVEL:-coarse}
if [ "$LEVEL" = coarse ]; then
  OUT=out/validation; REPORT=docs/VALIDATION.md
else
  OUT=out/validation-$LEVEL; REPORT=docs/VALIDATION-$LEVEL.md
fi
cargo build --release --quiet
mkdir -p "$OUT"
cp target/release/otm-var "$OUT/otm-var"
# Every start of the campaign appends the solver's commit: a resumed campaign lists them all.
git rev-parse --short HEAD > "$OUT/commit.txt" 2>/dev/null || true
tail -n 1 "$OUT/commits.txt" 2>/dev/null | grep -qx "$(cat "$OUT/commit.txt")" || cat "$OUT/commit.txt" >> "$OUT/commits.txt"
BIN=$OUT/otm-var
mkdir -p "$OUT/sweep" "$OUT/ballistic-limit" "$OUT/convergence" "$OUT/sensitivity"
# Every run with --keep-going: a material point left outside the hull of its nodes (or with a
# failed update) in the fragmenting plate is eroded, counted in kept_going_failures.
# Ballistic limit per thickness (bisection to 5 m/s: eight runs each). Every run goes on until
# its outcome is settled (the cases' end time is a 1 ms cap); an unsettled run stops its bisection.
$BIN ballistic-limit cases/ballistics/quarter-1.27mm.toml --level "$LEVEL" --thickness 0.8,1.0,1.27,1.6 \
  --range 100:400 --tolerance 5 --jobs 2 --keep-going --out "$OUT/ballistic-limit" --quiet > "$OUT/ballistic-limit/limit.txt"
# Residual velocity and perforation area over the campaign's speeds, four thicknesses, and four
# speeds within 30 m/s above each limit (where the Recht-Ipson curve is steepest). A speed the
# bisection already ran (100, 250 and 400 m/s, the fastest that did not perforate) is its run,
# taken from it (--reuse), not run again.
$BIN sweep cases/ballistics/quarter-1.27mm.toml --level "$LEVEL" --speeds 100:400:50 \
  --thicknesses 0.8,1.0,1.27,1.6 --above-limits "$OUT/ballistic-limit/ballistic-limit.csv" \
  --jobs 2 --keep-going --reuse "$OUT/ballistic-limit" --out "$OUT/sweep" --quiet
$BIN fit recht-ipson "$OUT/sweep/sweep.csv" > "$OUT/sweep/fit.txt"
# Sensitivity of the outcome to the fracture parameters (never tuned: a study, not a fit).
# Gc x 6: the ratio of a thin sheet's essential work of fracture to its plane-strain J_IC
# (63 against 10.6 kJ/m^2 for 1.8 mm Al 5754-H111 sheet: Abdellah et al., AIMS Materials
# Science 10(2), 370-389, 2023); energy = tensile: the deviatoric-volumetric split (Amor et al.
# 2009), the choice before the spectral one; energy = free: the whole stored energy, the first.
for s in "Gc-x0.5:fracture.critical_energy_release_rate={\"al6061-t6\"=5.45e3}" \
         "Gc-x2:fracture.critical_energy_release_rate={\"al6061-t6\"=2.18e4}" \
         "Gc-x6:fracture.critical_energy_release_rate={\"al6061-t6\"=6.54e4}" \
         "eps-0.6mm:fracture.epsilon=0.6e-3" "eps-1.2mm:fracture.epsilon=1.2e-3" \
         "energy-tensile:fracture.energy=\"tensile\"" "energy-free:fracture.energy=\"free\""; do
  name=${s%%:*}; set_=${s#*:}
  $BIN sweep cases/ballistics/quarter-1.27mm.toml --level "$LEVEL" --speeds 400 --jobs 2 --keep-going \
    --set "$set_" --out "$OUT/sensitivity/$name" --quiet > /dev/null
done
# Pictures of one run per thickness at 300 m/s: the sweep's own runs (measured on the plate at
# rest; `otm-var sweep` plots every run).
# The Taylor anvil.
# (A run killed without warning resumes from its wall-clock checkpoint, as campaign runs do.)
if [ ! -f "$OUT/taylor/summary.toml" ] || grep -q '^status = "interrupted"' "$OUT/taylor/summary.toml"; then
  if [ -f "$OUT/taylor/checkpoint/state.bin" ]; then
    $BIN resume "$OUT/taylor" --quiet --checkpoint-every 600
  else
    $BIN run cases/taylor-anvil/ofhc-copper-190.toml --level "$LEVEL" --out "$OUT/taylor" --force --quiet --checkpoint-every 600
  fi
fi
$BIN plot "$OUT/taylor" > /dev/null
# Convergence of the residual velocity at 300 m/s (the cases' speed) on the 1.27 mm plate
# (coarse campaign: coarse, medium, fine; a finer campaign adds the paper level of about 5e4
# points and the 1.6 mm plate, last because the paper runs are the longest). The campaign's
# own level is the sweep's run at 300 m/s, taken from it.
if [ "$LEVEL" = coarse ]; then
  $BIN convergence cases/ballistics/quarter-1.27mm.toml --levels coarse,medium,fine \
    --keep-going --reuse "$OUT/sweep" --out "$OUT/convergence" --quiet > "$OUT/convergence/fit.txt"
  # The fracture-scale study (eps fixed against eps = 3 spacings), its own script.
  sh scripts/fracture_scale.sh
else
  # The two plates' studies side by side, one run of each at a time on one thread: the
  # paper-level runs (the campaign's longest, hours each) then share the two cores, where one
  # study after the other would leave a core idle through each of them.
  pids=
  for h in 1.27 1.6; do
    dir=$OUT/convergence; [ "$h" = 1.27 ] || dir=$OUT/convergence-${h}mm
    mkdir -p "$dir"
    $BIN convergence "cases/ballistics/quarter-${h}mm.toml" --levels coarse,medium,fine,paper --jobs 1 --threads 1 \
      --keep-going --reuse "$OUT/sweep" --out "$dir" --quiet > "$dir/fit.txt" &
    pids="$pids $!"
  done
  for pid in $pids; do wait "$pid"; done
fi
# The time-step study (the same 1.27 mm run at other cfl factors), its own script.
LEVEL=$LEVEL sh scripts/time_step.sh
python3 scripts/validation_report.py "$OUT" "$REPORT" "$LEVEL"
