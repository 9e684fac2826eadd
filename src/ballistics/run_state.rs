//! Where a campaign's run stands (not run, interrupted, unsettled, done), read from its
//! directory's summary: what lets every campaign command resume, and refuse a directory that
//! holds a run of another level.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// One run of a campaign: the case, level, overrides and where it writes (also a Slurm
/// round's task, as written into its round file).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct RunSpec {
    pub case: PathBuf,
    pub level: Option<String>,
    pub overrides: Vec<String>,
    pub impact_speed: f64,
    pub directory: PathBuf,
}

pub(super) fn read_summary(path: &Path) -> Result<toml::Table> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))?;
    text.parse::<toml::Table>().with_context(|| format!("{}: not a summary", path.display()))
}

/// Where a spec's run stands.
#[derive(Clone, Debug, PartialEq)]
pub(super) enum RunState {
    /// No summary: not run, or killed before it wrote one.
    NotRun,
    /// Stopped by a signal with a checkpoint: resumed.
    Interrupted,
    /// Ended unsettled before what the spec now asks (a longer end time, or waiting for the
    /// hole to stop changing), or interrupted with a checkpoint this solver cannot read: run
    /// again from the start, since no checkpoint is kept at the end of a run.
    Unsettled(String),
    /// Finished (its status).
    Done(String),
}

/// Where a spec's run stands: a run that ended unsettled at an end time shorter than the
/// spec's case now sets (or perforated without waiting for the hole that the case now waits
/// for) is not done.
pub(super) fn state_of(spec: &RunSpec) -> Result<RunState> {
    let path = spec.directory.join("summary.toml");
    if !path.exists() {
        return Ok(RunState::NotRun);
    }
    let t = read_summary(&path)?;
    same_level(spec, &t, &path)?;
    let status = t.get("status").and_then(|s| s.as_str()).unwrap_or("unknown").to_string();
    if status == "interrupted" {
        // A checkpoint another solver wrote (a campaign resumed after an upgrade) cannot be
        // read: that run starts again.
        let format = crate::io::checkpoint::format_of(&spec.directory);
        if format == Some(crate::io::checkpoint::FORMAT) {
            return Ok(RunState::Interrupted);
        }
        return Ok(RunState::Unsettled(match format {
            Some(f) => format!(
                "interrupted, with a checkpoint of format {f} (this solver reads {})",
                crate::io::checkpoint::FORMAT
            ),
            None => "interrupted without a readable checkpoint".into(),
        }));
    }
    let Some(b) = t.get("ballistics").and_then(|b| b.as_table()) else { return Ok(RunState::Done(status)) };
    if status.starts_with("failed") {
        return Ok(RunState::Done(status));
    }
    let overrides: Vec<crate::case::Override> = spec
        .overrides
        .iter()
        .map(|o| crate::case::Override::parse(o).map_err(anyhow::Error::msg))
        .collect::<Result<_>>()?;
    let run = crate::case::LoadedCase::load(&spec.case, spec.level.as_deref(), &overrides)?.case.run;
    let reached = t.get("final_time").and_then(|v| v.as_float()).unwrap_or(0.0);
    let outcome = b.get("outcome").and_then(|v| v.as_str()).unwrap_or("");
    let perforated = outcome == "perforated";
    if !(perforated || outcome == "stopped") && reached < run.end_time * (1.0 - 1e-9) {
        return Ok(RunState::Unsettled(format!(
            "{outcome} at {:.1} us, and the end time is now {:.1} us",
            reached * 1e6,
            run.end_time * 1e6
        )));
    }
    if perforated && run.hole_settle_limit > 0.0 && b.get("hole_settle_time").is_none() {
        return Ok(RunState::Unsettled("perforated, but the hole was not watched until it stopped changing".into()));
    }
    Ok(RunState::Done(status))
}

/// A directory holding a run of another level (a campaign resumed with another `--level` into
/// the same `--out`) is an error: reusing that run would put another resolution in the table,
/// and running again would destroy it. Other overrides may change between resumes (a longer
/// `run.end_time` is how unsettled runs are settled). Summaries written before the `[run]`
/// table existed are taken as they are.
fn same_level(spec: &RunSpec, summary: &toml::Table, path: &Path) -> Result<()> {
    let Some(run) = summary.get("run").and_then(|r| r.as_table()) else { return Ok(()) };
    let level = run.get("level").and_then(|l| l.as_str());
    if level != spec.level.as_deref() {
        let name = |l: Option<&str>| l.map_or("no level (the case as written)".to_string(), |l| format!("level {l}"));
        bail!(
            "{}: holds a run at {}, and this campaign asks for {}: choose another --out",
            path.display(),
            name(level),
            name(spec.level.as_deref())
        );
    }
    Ok(())
}

/// Whether the directory of a spec without a summary (`RunState::NotRun`) holds a readable
/// checkpoint of this very run (the same case file, level, overrides in order and
/// `--keep-going`, no `--mode`; the case compared as `reusable` compares it): a run killed
/// without warning after it wrote one.
pub(super) fn killed_after_a_checkpoint(spec: &RunSpec, keep_going: bool) -> bool {
    let Ok(checkpoint) = crate::io::checkpoint::read(&spec.directory) else { return false };
    let identity = checkpoint.identity;
    let same_case = match (std::fs::canonicalize(&identity.case), std::fs::canonicalize(&spec.case)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    same_case
        && identity.level == spec.level
        && identity.overrides == spec.overrides
        && identity.keep_going == keep_going
        && identity.mode.is_none()
}

/// Whether a spec's directory holds a finished run.
pub(super) fn finished(spec: &RunSpec) -> bool {
    matches!(state_of(spec), Ok(RunState::Done(_)))
}

pub(super) fn status_of(summary: &Path) -> Result<String> {
    Ok(read_summary(summary)?.get("status").and_then(|s| s.as_str()).unwrap_or("unknown").to_string())
}

/// A finished run in one of the `from` campaign directories (searched two levels deep, as
/// campaigns lay out `CASE/SPEED` or `LEVEL`) that is the run `spec` asks for: the same case
/// file, level, overrides (in order) and `--keep-going`, and done by the spec's own standard
/// (settled, its hole watched). The first found, in the order of `from` and of the paths.
pub(super) fn reusable(spec: &RunSpec, keep_going: bool, from: &[PathBuf]) -> Result<Option<PathBuf>> {
    let case = std::fs::canonicalize(&spec.case).with_context(|| format!("{}: cannot read", spec.case.display()))?;
    for root in from {
        let mut found: Vec<PathBuf> = Vec::new();
        for entry in std::fs::read_dir(root).with_context(|| format!("{}: cannot read", root.display()))? {
            let first = entry?.path();
            found.push(first.clone());
            if first.is_dir() {
                found.extend(std::fs::read_dir(&first)?.filter_map(|e| e.ok().map(|e| e.path())));
            }
        }
        found.sort();
        for directory in found.into_iter().filter(|d| d.join("summary.toml").is_file()) {
            let Ok(summary) = read_summary(&directory.join("summary.toml")) else { continue };
            let Some(run) = summary.get("run").and_then(|r| r.as_table()) else { continue };
            let text = |key: &str| run.get(key).and_then(|v| v.as_str());
            let same_case = text("case").and_then(|c| std::fs::canonicalize(c).ok()).is_some_and(|c| c == case);
            let overrides: Option<Vec<&str>> =
                run.get("overrides").and_then(|o| o.as_array()).map(|o| o.iter().filter_map(|v| v.as_str()).collect());
            if same_case
                && text("level") == spec.level.as_deref()
                && overrides == Some(spec.overrides.iter().map(String::as_str).collect())
                && run.get("keep_going").and_then(|k| k.as_bool()) == Some(keep_going)
                && matches!(state_of(&RunSpec { directory: directory.clone(), ..spec.clone() }), Ok(RunState::Done(_)))
            {
                return Ok(Some(directory));
            }
        }
    }
    Ok(None)
}

/// Put a copy of the finished run `from` at `to` (hard links where the file system allows,
/// copies elsewhere), with `reused-from.txt` naming its source. Built beside `to` and renamed
/// into place, so that `to` never holds half a run; whatever `to` held (an unfinished run) goes.
pub(super) fn take_run(from: &Path, to: &Path) -> Result<()> {
    fn link_tree(from: &Path, to: &Path) -> Result<()> {
        std::fs::create_dir_all(to).with_context(|| format!("{}: cannot create", to.display()))?;
        for entry in std::fs::read_dir(from).with_context(|| format!("{}: cannot read", from.display()))? {
            let source = entry?.path();
            let target = to.join(source.file_name().expect("a directory entry has a name"));
            if source.is_dir() {
                link_tree(&source, &target)?;
            } else if std::fs::hard_link(&source, &target).is_err() {
                std::fs::copy(&source, &target).with_context(|| format!("copying {}", source.display()))?;
            }
        }
        Ok(())
    }
    let staging = to.with_extension("reusing");
    if staging.exists() {
        std::fs::remove_dir_all(&staging)?;
    }
    link_tree(from, &staging)?;
    std::fs::write(staging.join("reused-from.txt"), format!("{}\n", from.display()))?;
    if to.exists() {
        std::fs::remove_dir_all(to).with_context(|| format!("{}: cannot replace", to.display()))?;
    }
    std::fs::rename(&staging, to).with_context(|| format!("{}: cannot create", to.display()))?;
    Ok(())
}
