//! The Slurm scheduler of the campaign commands without a cluster: stand-in `sbatch` and
//! `squeue` on the PATH (the stand-in runs every array task at once, as Slurm would, through
//! the batch script otm-var wrote). The same commands against a real one-node Slurm are in
//! `scripts/slurm-test.sh`, which `.ci/run` runs after the tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn otm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_otm-var"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("otm-slurm-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A directory with stand-ins for `sbatch` (running the tasks, or refusing) and `squeue`.
fn stand_ins(dir: &Path, refuse: bool) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let sbatch = if refuse {
        "#!/bin/sh\necho 'sbatch: error: invalid partition specified: nosuch' >&2\nexit 1\n".to_string()
    } else {
        r#"#!/bin/sh
array=; output=; script=
for a in "$@"; do
  case "$a" in
    --array=*) array=${a#--array=} ;;
    --output=*) output=${a#--output=} ;;
    --*) ;;
    *) script=$a ;;
  esac
done
echo "$@" >> "$(dirname "$0")/sbatch.calls"
i=0
while [ "$i" -le "${array#0-}" ]; do
  log=$(printf '%s' "$output" | sed "s/%a/$i/")
  SLURM_ARRAY_TASK_ID=$i sh "$script" > "$log" 2>&1
  i=$((i + 1))
done
echo 42
"#
        .to_string()
    };
    for (name, text) in [("sbatch", sbatch.as_str()), ("squeue", "#!/bin/sh\nexit 0\n")] {
        let path = bin.join(name);
        std::fs::write(&path, text).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    bin
}

fn sweep(out: &Path, path: Option<&Path>, extra: &[&str]) -> Output {
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-0.8mm.toml");
    let mut c = otm();
    c.arg("sweep")
        .arg(&case)
        .args(["--level", "coarse", "--speeds", "150,300", "--set", "run.end_time=1e-6", "--threads", "1", "--out"])
        .arg(out)
        .args(extra);
    if let Some(p) = path {
        c.env("PATH", format!("{}:{}", p.display(), std::env::var("PATH").unwrap_or_default()));
    }
    c.output().unwrap()
}

fn summary(dir: &Path) -> toml::Table {
    let mut t: toml::Table = std::fs::read_to_string(dir.join("summary.toml")).unwrap().parse().unwrap();
    for timing in ["wall_time", "material_point_steps_per_second", "stage_seconds"] {
        t.remove(timing);
    }
    t
}

/// Every run of a round is a task of one array job; each task's run is the one the local
/// scheduler makes (summaries equal but for wall times, histories byte for byte), and its log
/// is where the round says.
#[test]
fn a_slurm_round_runs_the_same_runs_as_the_local_scheduler() {
    let dir = scratch("same");
    let bin = stand_ins(&dir, false);
    let (slurm, local) = (dir.join("slurm-sweep"), dir.join("local-sweep"));
    let r = sweep(&slurm, Some(&bin), &["--scheduler", "slurm", "--cpus-per-task", "1", "--slurm-time", "10"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let calls = std::fs::read_to_string(bin.join("sbatch.calls")).unwrap();
    assert_eq!(calls.lines().count(), 1, "one array job for the sweep: {calls}");
    assert!(
        calls.contains("--array=0-1") && calls.contains("--cpus-per-task=1") && calls.contains("--time=10"),
        "{calls}"
    );
    let r = sweep(&local, None, &["--jobs", "2"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for v in ["V150", "V300"] {
        let (a, b) = (slurm.join("quarter-0.8mm").join(v), local.join("quarter-0.8mm").join(v));
        assert_eq!(summary(&a), summary(&b), "{v}: summaries differ");
        assert!(std::fs::read(a.join("history.csv")).unwrap() == std::fs::read(b.join("history.csv")).unwrap(), "{v}");
    }
    for i in 0..2 {
        let log = std::fs::read_to_string(slurm.join(format!("slurm/round-0_{i}.log"))).unwrap();
        assert!(log.contains("finished (completed)"), "task {i}: {log}");
    }
    // Run again: nothing to submit, the table is rebuilt from the finished runs.
    let r = sweep(&slurm, Some(&bin), &["--scheduler", "slurm"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(std::fs::read_to_string(bin.join("sbatch.calls")).unwrap(), calls, "nothing resubmitted");
    let status = otm().arg("campaign").arg("status").arg(&slurm).output().unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success() && text.contains("2 runs: 2 done, 0 running, 0 pending, 0 failed"), "{text}");
}

/// `sbatch` refusing or missing: a clear error naming it, and nothing written.
#[test]
fn a_refused_or_impossible_submission_writes_nothing() {
    let dir = scratch("refused");
    let bin = stand_ins(&dir, true);
    let out = dir.join("refused");
    let r = sweep(&out, Some(&bin), &["--scheduler", "slurm", "--slurm-partition", "nosuch"]);
    let message = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{message}");
    assert!(message.contains("`sbatch") && message.contains("invalid partition"), "{message}");
    assert!(!out.exists(), "a refused submission leaves nothing: {:?}", std::fs::read_dir(&out).map(|d| d.count()));
    let empty = dir.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/ballistics/quarter-0.8mm.toml");
    let out = dir.join("missing");
    let r = otm()
        .arg("sweep")
        .arg(&case)
        .args(["--speeds", "150", "--scheduler", "slurm", "--out"])
        .arg(&out)
        .env("PATH", &empty)
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.code() == Some(1) && message.contains("`sbatch` not found"), "{message}");
    assert!(!out.exists(), "nothing written without sbatch");
    let r = sweep(&dir.join("local"), None, &["--detach"]);
    let message = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.code() == Some(1) && message.contains("need --scheduler slurm"), "{message}");
}
