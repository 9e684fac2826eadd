//! Campaign rounds on a Slurm cluster: every run of a round becomes a task of one
//! `sbatch --array` job, each task an ordinary campaign run (`otm-var campaign task`, which
//! runs or resumes it exactly as the local scheduler does) writing the same output directory.
//!
//! A round is three files under the campaign's `slurm/`: `round-K.toml` (the runs, and how to
//! run them), `round-K.sh` (the batch script) and `round-K.job` (the job id, once submitted);
//! task `i` logs to `round-K_i.log`. Final states come from the runs' own files (a summary, the
//! directory's lock), not from `sacct`, which needs an accounting database most one-node
//! clusters lack. A task killed by the scheduler (time limit) leaves an interrupted run with a
//! checkpoint (Slurm sends SIGTERM first); the next round resumes it.

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::process::Command;

/// How the campaign's rounds are submitted.
#[derive(Clone, Debug, Default)]
pub struct SlurmOptions {
    /// The campaign's directory (`slurm/` goes there).
    pub campaign: PathBuf,
    pub partition: Option<String>,
    /// `--time` of every task (Slurm's formats: minutes, `MM:SS`, `HH:MM:SS`, `D-HH`).
    pub time: Option<String>,
    pub cpus_per_task: usize,
    /// Further `sbatch` options, passed through as given.
    pub extra: Vec<String>,
    /// Submit and return without waiting.
    pub detach: bool,
    /// No progress display.
    pub quiet: bool,
}

/// A round's runs and how each task runs its run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Round {
    pub program: PathBuf,
    pub threads: usize,
    pub keep_going: bool,
    /// Wall seconds between each run's checkpoints (`--checkpoint-every`).
    #[serde(default)]
    pub checkpoint_every: Option<f64>,
    pub runs: Vec<TaskRun>,
}

/// One task of a round: a campaign's run.
pub use super::run_state::RunSpec as TaskRun;

/// A round submitted and left running (`--detach`): not an error, the command's result.
#[derive(Debug, thiserror::Error)]
#[error("submitted Slurm job {job} ({runs} runs, logs in {logs}); follow it with `otm-var campaign status {campaign}`, and run the same command again to continue once it is done")]
pub struct Detached {
    pub job: String,
    pub runs: usize,
    pub logs: String,
    pub campaign: String,
}

fn slurm_dir(campaign: &Path) -> PathBuf {
    campaign.join("slurm")
}

/// The rounds written so far, in order: (index, path of `round-K.toml`).
pub fn rounds(campaign: &Path) -> Vec<(usize, PathBuf)> {
    let mut found: Vec<(usize, PathBuf)> = std::fs::read_dir(slurm_dir(campaign))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let k = name.strip_prefix("round-")?.strip_suffix(".toml")?.parse().ok()?;
            Some((k, e.path()))
        })
        .collect();
    found.sort();
    found
}

/// Read a round's description.
pub fn read_round(path: &Path) -> Result<Round> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    toml::from_str(&text).with_context(|| format!("{}: not a campaign round", path.display()))
}

/// Quote for `sh`.
fn quoted(text: &str) -> String {
    format!("'{}'", text.replace('\'', r"'\''"))
}

/// Run `program args` and return its stdout, or an error naming the command and saying why.
fn command_output(program: &str, args: &[String]) -> Result<String> {
    let output = Command::new(program).args(args).output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            anyhow::anyhow!("`{program}` not found: is Slurm installed and on PATH? (nothing was submitted)")
        } else {
            anyhow::anyhow!("`{program}` could not be started: {e}")
        }
    })?;
    if !output.status.success() {
        bail!(
            "`{program} {}` refused ({}): {}",
            args.join(" "),
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&output.stdout).trim().to_string())
}

/// Whether Slurm still knows job `job` as pending or running.
fn job_active(job: &str) -> Result<bool> {
    // `squeue -j` of a job that has left the queue fails ("Invalid job id") once the
    // controller forgets it, or lists nothing: both mean it is over.
    match Command::new("squeue").args(["-h", "-j", job, "-o", "%i"]).output() {
        Ok(o) if o.status.success() => Ok(!String::from_utf8_lossy(&o.stdout).trim().is_empty()),
        Ok(_) => Ok(false),
        Err(e) => Err(anyhow::anyhow!("`squeue` could not be started: {e}")),
    }
}

/// Submit `runs` as one array job and (unless detached) wait for every task to end. The
/// round's files are removed again if `sbatch` is missing or refuses, so nothing is left.
pub fn run_round(options: &SlurmOptions, round: Round) -> Result<()> {
    let dir = slurm_dir(&options.campaign);
    let k = rounds(&options.campaign).last().map_or(0, |(k, _)| k + 1);
    let (list, script, job_file) =
        (dir.join(format!("round-{k}.toml")), dir.join(format!("round-{k}.sh")), dir.join(format!("round-{k}.job")));
    let n = round.runs.len();
    let log = dir.join(format!("round-{k}_%a.log"));
    let mut args = vec![
        "--parsable".to_string(),
        format!("--array=0-{}", n - 1),
        format!("--job-name=otm-var-{}", options.campaign.file_name().and_then(|f| f.to_str()).unwrap_or("campaign")),
        format!("--output={}", log.display()),
        format!("--cpus-per-task={}", options.cpus_per_task.max(1)),
    ];
    if let Some(p) = &options.partition {
        args.push(format!("--partition={p}"));
    }
    if let Some(t) = &options.time {
        args.push(format!("--time={t}"));
    }
    args.extend(options.extra.iter().cloned());
    args.push(script.display().to_string());
    let text = toml::to_string(&round).context("serialising the round")?;
    let batch = format!(
        "#!/bin/sh\n# otm-var campaign round {k}: {n} runs, one per array task.\nexec {} campaign task {} \"$SLURM_ARRAY_TASK_ID\"\n",
        quoted(&round.program.display().to_string()),
        quoted(&std::path::absolute(&list).unwrap_or(list.clone()).display().to_string())
    );
    let created_dir = !dir.exists();
    let submitted = (|| -> Result<String> {
        crate::io::write_atomic(&list, text.as_bytes()).with_context(|| format!("{}: cannot write", list.display()))?;
        crate::io::write_atomic(&script, batch.as_bytes())
            .with_context(|| format!("{}: cannot write", script.display()))?;
        let out = command_output("sbatch", &args)?;
        // `--parsable` prints `jobid` or `jobid;cluster`.
        let job = out.split(';').next().unwrap_or_default().trim().to_string();
        if job.is_empty() || !job.bytes().all(|b| b.is_ascii_digit()) {
            bail!("`sbatch` printed no job id: `{out}`");
        }
        Ok(job)
    })();
    let job = match submitted {
        Ok(job) => job,
        Err(e) => {
            let _ = std::fs::remove_file(&list);
            let _ = std::fs::remove_file(&script);
            if created_dir {
                let _ = std::fs::remove_dir(&dir);
                // The campaign directory too, if this submission made it and left it empty.
                let _ = std::fs::remove_dir(&options.campaign);
            }
            return Err(e);
        }
    };
    crate::io::write_atomic(&job_file, job.as_bytes())
        .with_context(|| format!("{}: cannot write", job_file.display()))?;
    if options.detach {
        return Err(Detached {
            job,
            runs: n,
            logs: dir.display().to_string(),
            campaign: options.campaign.display().to_string(),
        }
        .into());
    }
    let directories: Vec<PathBuf> = round.runs.iter().map(|r| r.directory.clone()).collect();
    wait(options, &job, &directories)
}

/// Wait for the earlier rounds (a detached one, or one of an interrupted command) whose job is
/// still queued or running and that hold any of `directories`: their runs are not submitted
/// twice.
pub fn wait_for_earlier_rounds(options: &SlurmOptions, directories: &[PathBuf]) -> Result<()> {
    for (k, path) in rounds(&options.campaign) {
        let Ok(job) = std::fs::read_to_string(slurm_dir(&options.campaign).join(format!("round-{k}.job"))) else {
            continue;
        };
        let round = read_round(&path)?;
        let runs: Vec<PathBuf> =
            round.runs.iter().map(|r| r.directory.clone()).filter(|d| directories.contains(d)).collect();
        if !runs.is_empty() && job_active(job.trim())? {
            if !options.quiet {
                eprintln!(
                    "otm-var: Slurm job {} (round {k}) still holds {} of these runs: waiting for it",
                    job.trim(),
                    runs.len()
                );
            }
            wait(options, job.trim(), &runs)?;
        }
    }
    Ok(())
}

/// Poll until job `job` has left the queue, showing how many of `runs` have ended.
fn wait(options: &SlurmOptions, job: &str, runs: &[PathBuf]) -> Result<()> {
    use std::io::IsTerminal;
    let ended = || runs.iter().filter(|d| state_of(d, None).ended()).count();
    let bar = (!options.quiet && std::io::stderr().is_terminal()).then(|| {
        let bar = indicatif::ProgressBar::new(runs.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("Slurm job {msg} {bar:30} {pos}/{len} runs ended, {elapsed}")
                .expect("valid template"),
        );
        bar.set_message(job.to_string());
        bar
    });
    if !options.quiet && bar.is_none() {
        eprintln!("otm-var: Slurm job {job}: waiting for {} runs", runs.len());
    }
    let mut last_line = std::time::Instant::now();
    while job_active(job)? {
        let done = ended();
        if let Some(bar) = &bar {
            bar.set_position(done as u64);
        } else if !options.quiet && last_line.elapsed().as_secs() >= 30 {
            eprintln!("otm-var: Slurm job {job}: {done}/{} runs ended", runs.len());
            last_line = std::time::Instant::now();
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    Ok(())
}

/// Where one run of a campaign stands.
#[derive(Clone, Debug, PartialEq)]
pub enum RunState {
    /// Finished; the summary's status (`completed`, or `failed: ...` for a numerical failure).
    Done(String),
    /// Stopped with a checkpoint (Ctrl-C, or the scheduler's SIGTERM at its time limit):
    /// resumed by the next round.
    Interrupted,
    /// A process holds its directory's lock.
    Running,
    /// Submitted, its job still queued.
    Pending,
    /// Neither running nor queued, and no summary: the task died (see its log).
    Lost,
}

impl RunState {
    /// No longer pending or running.
    pub fn ended(&self) -> bool {
        !matches!(self, RunState::Running | RunState::Pending)
    }
}

/// Whether a process holds the lock of an output directory.
fn locked(directory: &Path) -> bool {
    let Ok(file) = std::fs::File::open(directory.join(crate::io::LOCK_FILE)) else { return false };
    // Shared and for an instant (a run starting meanwhile retries its exclusive lock).
    matches!(file.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock))
}

/// The state of the run writing `directory`; `job_active` says whether its job is queued.
pub fn state_of(directory: &Path, job_active: Option<bool>) -> RunState {
    if locked(directory) {
        return RunState::Running;
    }
    let summary = directory.join("summary.toml");
    if let Some(status) = std::fs::read_to_string(&summary)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("status").and_then(|s| s.as_str()).map(str::to_string))
    {
        return if status == "interrupted" { RunState::Interrupted } else { RunState::Done(status) };
    }
    match job_active {
        Some(true) | None => RunState::Pending,
        Some(false) => RunState::Lost,
    }
}

/// After a round: every run that did not finish, with its task's log, as one error (the runs
/// that did are kept; the same command resumes the others).
pub fn check_round(campaign: &Path, directories: &[PathBuf]) -> Result<()> {
    let Some((k, path)) = rounds(campaign).pop() else { return Ok(()) };
    let round = read_round(&path)?;
    let mut problems = Vec::new();
    for (i, run) in round.runs.iter().enumerate() {
        if !directories.contains(&run.directory) {
            continue;
        }
        let log = slurm_dir(campaign).join(format!("round-{k}_{i}.log"));
        match state_of(&run.directory, Some(false)) {
            RunState::Done(_) => {}
            RunState::Interrupted => problems.push(format!(
                "{}: interrupted (killed by the scheduler, e.g. at its time limit; checkpoint kept), log {}",
                run.directory.display(),
                log.display()
            )),
            other => problems.push(format!(
                "{}: {} without a summary, log {}{}",
                run.directory.display(),
                if other == RunState::Running { "still running" } else { "ended" },
                log.display(),
                last_line(&log).map(|l| format!(": {l}")).unwrap_or_default()
            )),
        }
    }
    if let Some(first) = problems.first() {
        bail!(
            "{} of the round's runs did not finish (run the same command again to resume them; finished runs are kept): {first}{}",
            problems.len(),
            if problems.len() > 1 { format!(" (and {} more)", problems.len() - 1) } else { String::new() }
        );
    }
    Ok(())
}

fn last_line(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.lines().rev().find(|l| !l.trim().is_empty()).map(|l| l.trim().to_string())
}

/// `otm-var campaign status DIR`: every run of the campaign (the Slurm rounds' runs, or the
/// run directories found under DIR) with its state, and the counts.
pub fn status_report(campaign: &Path) -> Result<String> {
    if !campaign.is_dir() {
        bail!("{}: no such campaign directory", campaign.display());
    }
    let mut runs: Vec<(PathBuf, RunState, String)> = Vec::new();
    for (k, path) in rounds(campaign) {
        let round = read_round(&path)?;
        let job = std::fs::read_to_string(slurm_dir(campaign).join(format!("round-{k}.job"))).ok();
        let active = match &job {
            Some(j) => Some(job_active(j.trim()).unwrap_or(false)),
            None => Some(false),
        };
        for (i, run) in round.runs.iter().enumerate() {
            let state = state_of(&run.directory, active);
            let log = slurm_dir(campaign).join(format!("round-{k}_{i}.log"));
            let detail = format!("round {k}, job {}, log {}", job.as_deref().unwrap_or("?").trim(), log.display());
            runs.retain(|(d, _, _)| d != &run.directory);
            runs.push((run.directory.clone(), state, detail));
        }
    }
    if runs.is_empty() {
        // A local campaign: its run directories.
        let mut found = Vec::new();
        collect_runs(campaign, 3, &mut found);
        found.sort();
        runs = found.into_iter().map(|d| (d.clone(), state_of(&d, Some(false)), String::new())).collect();
    }
    let mut out = String::new();
    let mut counts = [0usize; 5];
    for (dir, state, detail) in &runs {
        let (slot, text) = match state {
            RunState::Done(s) if s.starts_with("failed") => (3, s.clone()),
            RunState::Done(s) => (0, s.clone()),
            RunState::Running => (1, "running".into()),
            RunState::Pending => (2, "pending".into()),
            RunState::Interrupted => (4, "interrupted (resumed by the next round)".into()),
            RunState::Lost => (3, "failed: ended without a summary".into()),
        };
        counts[slot] += 1;
        out.push_str(&format!(
            "{}: {text}{}\n",
            dir.display(),
            if detail.is_empty() { String::new() } else { format!(" ({detail})") }
        ));
    }
    out.push_str(&format!(
        "{} runs: {} done, {} running, {} pending, {} failed, {} interrupted\n",
        runs.len(),
        counts[0],
        counts[1],
        counts[2],
        counts[3],
        counts[4]
    ));
    Ok(out)
}

/// Directories under `dir` (to `depth` levels) that hold a run.
fn collect_runs(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) {
    if dir.join("summary.toml").exists() || dir.join(crate::io::LOCK_FILE).exists() {
        out.push(dir.to_path_buf());
        return;
    }
    if depth == 0 {
        return;
    }
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        if entry.file_type().is_ok_and(|t| t.is_dir()) {
            collect_runs(&entry.path(), depth - 1, out);
        }
    }
}
