#!/usr/bin/env bash
# A real Slurm in the tests (issue #21): a one-node cluster on this machine (shared/SLURM.md),
# a small sweep through `--scheduler slurm` compared with the same sweep run locally, a detached
# round and `campaign status`, refusals that write nothing, and a task killed by its time limit
# reported and resumed. Installs slurm-wlm and munge from Debian when they are missing, stops
# every daemon it started (also when a check fails).
#
#   scripts/slurm-test.sh [OTM_VAR_BINARY]     (default target/release/otm-var)
set -euo pipefail
cd "$(dirname "$0")/.."
OTM=$(realpath "${1:-target/release/otm-var}")
[ -x "$OTM" ] || { echo "slurm-test: $OTM: no otm-var binary (cargo build --release first)" >&2; exit 1; }
start=$(date +%s)
say() { echo "slurm-test [$(($(date +%s) - start)) s]: $*"; }
fail() { echo "slurm-test: FAILED: $*" >&2; exit 1; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    say "installing slurm-wlm and munge from Debian"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y -q slurm-wlm munge >/dev/null 2>&1 || { apt-get update -q >/dev/null && apt-get install -y -q slurm-wlm munge >/dev/null; }
fi
if [ ! -s /etc/munge/munge.key ]; then
    mungekey -c -k /etc/munge/munge.key && chown munge:munge /etc/munge/munge.key
fi

D=$(mktemp -d /tmp/otm-slurm.XXXXXX)
started_munge=0
stop() {
    local rc=$?
    for f in "$D/slurmd.bgpid" "$D/ctld.bgpid"; do
        [ -f "$f" ] || continue
        p=$(cat "$f")
        kill "$p" 2>/dev/null || true
        for _ in $(seq 100); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
        kill -9 "$p" 2>/dev/null || true
    done
    if [ "$started_munge" = 1 ] && [ -f /run/munge/munged.pid ]; then
        p=$(cat /run/munge/munged.pid)
        kill "$p" 2>/dev/null || true
        for _ in $(seq 100); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    fi
    if [ "$rc" = 0 ]; then rm -rf "$D"; else echo "slurm-test: logs kept in $D" >&2; fi
    exit "$rc"
}
trap stop EXIT

if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    mkdir -p /run/munge && chown munge:munge /run/munge
    runuser -u munge -- /usr/sbin/munged
    started_munge=1
    for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
fi

H=$(hostname -s)
MEM=$(($(free -m | awk '/^Mem:/ {print $2}') - 1024))
mkdir -p "$D"/{state,spool,log}
cat >"$D/slurm.conf" <<EOF
ClusterName=otmtest
SlurmctldHost=$H
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/log/slurmctld.log
SlurmdLogFile=$D/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$D/log/jobcomp.log
MailProg=/bin/true
ReturnToService=2
# A task past its time limit gets SIGTERM, then SIGKILL 5 s later (default 30 s).
KillWait=5
SchedulerParameters=sched_interval=2
NodeName=$H CPUs=2 Sockets=1 CoresPerSocket=2 ThreadsPerCore=1 RealMemory=$MEM State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$D/slurm.conf
setsid slurmctld -D -f "$SLURM_CONF" >"$D/log/slurmctld.out" 2>&1 </dev/null &
echo $! >"$D/ctld.bgpid"
for _ in $(seq 100); do scontrol ping 2>/dev/null | grep -q UP && break; sleep 0.2; done
setsid slurmd -D -f "$SLURM_CONF" >"$D/log/slurmd.out" 2>&1 </dev/null &
echo $! >"$D/slurmd.bgpid"
for _ in $(seq 100); do [ "$(sinfo -h -o %t 2>/dev/null)" = idle ] && break; sleep 0.2; done
[ "$(sinfo -h -o %t)" = idle ] || fail "the node did not come up (see $D/log)"
say "cluster up"

CASE=cases/ballistics/quarter-1.27mm.toml
COMMON=(--set run.end_time=2e-6 --threads 1 --quiet)
SWEEP=(sweep "$CASE" --speeds 300,350 "${COMMON[@]}")
ONE=(sweep "$CASE" --speeds 250 "${COMMON[@]}")

# 1. The sweep through Slurm and locally: the same runs (summaries equal but for wall times).
"$OTM" "${SWEEP[@]}" --scheduler slurm --cpus-per-task 1 --slurm-partition debug --out "$D/slurm-sweep" \
    || fail "the Slurm sweep failed"
say "Slurm sweep done"
"$OTM" "${SWEEP[@]}" --jobs 2 --out "$D/local-sweep" || fail "the local sweep failed"
say "local sweep done"
python3 - "$D/slurm-sweep" "$D/local-sweep" <<'EOF' || fail "Slurm and local runs differ"
import pathlib, sys, tomllib
slurm, local = map(pathlib.Path, sys.argv[1:])
timing = {"wall_time", "material_point_steps_per_second", "stage_seconds"}
runs = sorted(p.parent.relative_to(slurm) for p in slurm.rglob("summary.toml"))
assert len(runs) == 2, f"expected two runs, found {runs}"
for run in runs:
    a = tomllib.loads((slurm / run / "summary.toml").read_text())
    b = tomllib.loads((local / run / "summary.toml").read_text())
    for k in timing:
        a.pop(k, None); b.pop(k, None)
    assert a == b, f"{run}: summaries differ"
    assert (slurm / run / "history.csv").read_bytes() == (local / run / "history.csv").read_bytes(), f"{run}: histories differ"
def rows(path):
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    drop = {head.index("wall_time"), head.index("directory")}
    return [[c for i, c in enumerate(l.split(",")) if i not in drop] for l in lines[1:]]
assert rows(slurm / "sweep.csv") == rows(local / "sweep.csv"), "sweep tables differ"
print(f"slurm-test: {len(runs)} runs identical (summaries but wall times, histories byte for byte, sweep table)")
EOF
[ -n "$(ls "$D"/slurm-sweep/slurm/*.log 2>/dev/null)" ] || fail "no Slurm task logs"

# 2. Detached: submit and exit; status says what is where; the same command then finishes it.
out=$("$OTM" "${ONE[@]}" --scheduler slurm --cpus-per-task 1 --detach --out "$D/detached") \
    || fail "the detached submission failed"
echo "$out" | grep -q "submitted" || fail "detach did not say what it submitted: $out"
"$OTM" campaign status "$D/detached" | tee "$D/status.txt" | grep -Eq "pending|running|done" \
    || fail "campaign status: $(cat "$D/status.txt")"
# At once, while the job may still be queued: the command waits for it instead of submitting
# the run again, then writes the table.
"$OTM" "${ONE[@]}" --scheduler slurm --cpus-per-task 1 --out "$D/detached" || fail "collecting the detached sweep"
[ -f "$D/detached/sweep.csv" ] || fail "no table after the detached round"
[ "$(ls "$D"/detached/slurm/round-*.toml | wc -l)" = 1 ] || fail "the detached run was submitted again"
"$OTM" campaign status "$D/detached" | grep -q "1 done" || fail "the detached run is not done: $("$OTM" campaign status "$D/detached")"
say "detach and status done"

# 3. sbatch refusing (no such partition) or missing: a clear error, nothing written.
if "$OTM" "${SWEEP[@]}" --scheduler slurm --slurm-partition nosuchpartition --out "$D/refused" 2>"$D/refused.err"; then
    fail "a refused submission succeeded"
fi
grep -q "sbatch" "$D/refused.err" || fail "the refusal does not name sbatch: $(cat "$D/refused.err")"
[ -z "$(find "$D/refused" -type f 2>/dev/null)" ] || fail "a refused submission wrote $(find "$D/refused" -type f)"
if PATH=/nonexistent "$OTM" "${SWEEP[@]}" --scheduler slurm --out "$D/nosbatch" 2>"$D/nosbatch.err"; then
    fail "a submission without sbatch succeeded"
fi
grep -q "sbatch" "$D/nosbatch.err" || fail "the missing sbatch is not named: $(cat "$D/nosbatch.err")"
[ -z "$(find "$D/nosbatch" -type f 2>/dev/null)" ] || fail "a submission without sbatch wrote files"
say "refusals done"

# 4. A task killed by its time limit (1 min, which Slurm enforces up to a minute late; this run
#    needs about 3.5 min on one core: medium level to 30 us at a third of the case's cfl number;
#    at the case's own, 73 s since the step got faster, and it finished before Slurm killed it)
#    is reported, and the same command resumes it from its checkpoint (SIGTERM writes one).
LONG=(sweep "$CASE" --speeds 300 --level medium --set run.end_time=30e-6 --set solver.cfl=0.1 --keep-going --threads 1 --quiet --out "$D/timeout")
if "$OTM" "${LONG[@]}" --scheduler slurm --cpus-per-task 1 --slurm-time 1 2>"$D/timeout.err"; then
    fail "a task past its time limit was not reported"
fi
grep -q "interrupted" "$D/timeout.err" || fail "the time limit is not reported: $(cat "$D/timeout.err")"
run=$(dirname "$(find "$D/timeout" -name summary.toml | head -1)")
grep -q 'status = "interrupted"' "$run/summary.toml" || fail "the killed run's summary: $(head -3 "$run/summary.toml")"
[ -f "$run/checkpoint/state.bin" ] || fail "no checkpoint from the killed task"
say "time limit reported; resuming"
"$OTM" "${LONG[@]}" --scheduler slurm --cpus-per-task 2 || fail "the resumed round failed"
grep -q 'status = "completed"' "$run/summary.toml" || fail "the resumed run did not complete"
grep -q "resuming" "$D"/timeout/slurm/round-1_0.log || fail "the second round did not resume the run"
say "passed"
