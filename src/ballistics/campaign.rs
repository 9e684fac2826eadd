//! Campaigns of ballistic runs (METHOD.md section 7): sweeps over impact speed and plate
//! thickness, the ballistic-limit bisection, the convergence study and the Recht-Ipson fit.
//!
//! Every run of a campaign is an ordinary `otm-var run` in a child process with its own output
//! directory under the campaign's; a run whose directory already holds a summary is not redone
//! (an interrupted one is resumed), so every campaign command is resumable.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

pub use super::run_state::RunSpec;
use super::run_state::{finished, read_summary, state_of, status_of, RunState};

pub use super::fits::{fit_convergence, fit_recht_ipson, recht_ipson};

/// The measures of one finished ballistic run (a row of a sweep's CSV).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunRecord {
    /// Plate thickness (mm), from the case name.
    pub thickness_mm: f64,
    /// Nominal impact speed (m/s) as requested.
    pub impact_speed: f64,
    pub residual_velocity: f64,
    pub perforated: bool,
    pub perforation_area: f64,
    pub plug_mass: f64,
    pub projectile_mass: f64,
    pub peak_temperature: f64,
    pub nodes: i64,
    pub material_points: i64,
    pub wall_time: f64,
    /// Material points failed by `--keep-going` (left without max-ent functions, failed updates).
    pub kept_going_failures: i64,
    /// Material points of the fracturing plate eroded because no remedy gave them max-ent
    /// functions (`unsupported_points` of the summary; absent from tables before 2026-12-15).
    #[serde(default)]
    pub unsupported_points: i64,
    /// The open area of the hole seen along the axis (m^2); `perforation_area` is the
    /// largest gauge pin through it (absent from tables before 2026-12-19, when
    /// `perforation_area` was the open area).
    #[serde(default = "not_measured")]
    pub open_area: f64,
    /// The `[ballistics]` outcome (`perforated`, `stopped`, `undecided at the end time`, ...);
    /// empty in tables before 2026-12-19.
    #[serde(default)]
    pub outcome: String,
    /// Whether the outcome was settled when the run ended (the projectile turned back, or left
    /// with a steady velocity and the hole stopped changing where the run waited for it).
    /// Tables before 2026-12-19 did not say: their runs are taken as settled.
    #[serde(default = "settled_before_it_was_recorded")]
    pub settled: bool,
    pub status: String,
    pub directory: String,
}

fn not_measured() -> f64 {
    f64::NAN
}

fn settled_before_it_was_recorded() -> bool {
    true
}

impl RunRecord {
    /// A run that ended in a numerical failure measures nothing, and one whose outcome was not
    /// settled at its end time (still moving on in the plate, or its exit velocity not yet
    /// steady) has not decided whether it perforates: the fits, the bisection and the figures
    /// leave both out.
    pub fn usable(&self) -> bool {
        !self.status.starts_with("failed") && self.settled
    }
}

/// A parsed `A:B:STEP` range (inclusive of B when it lands on the grid).
pub fn parse_speeds(text: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = text.split(':').collect();
    let num = |s: &str| s.trim().parse::<f64>().with_context(|| format!("--speeds `{text}`: `{s}` is not a number"));
    match parts.len() {
        1 => Ok(text.split(',').map(num).collect::<Result<Vec<_>>>()?),
        3 => {
            let (a, b, step) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
            if !(step > 0.0) || !(b >= a) || !(a > 0.0) {
                bail!("--speeds `{text}`: need 0 < A <= B and STEP > 0 in A:B:STEP");
            }
            let n = ((b - a) / step + 1e-9).floor() as usize;
            Ok((0..=n).map(|i| a + step * i as f64).collect())
        }
        _ => bail!("--speeds `{text}`: expected A:B:STEP or a comma-separated list"),
    }
}

/// A `LO:HI` range.
pub fn parse_range(text: &str) -> Result<(f64, f64)> {
    let parts: Vec<&str> = text.split(':').collect();
    let (Some(a), Some(b), 2) = (parts.first(), parts.get(1), parts.len()) else {
        bail!("--range `{text}`: expected LO:HI");
    };
    let (a, b): (f64, f64) = (
        a.trim().parse().with_context(|| format!("--range `{text}`"))?,
        b.trim().parse().with_context(|| format!("--range `{text}`"))?,
    );
    if !(a > 0.0 && b > a) {
        bail!("--range `{text}`: need 0 < LO < HI");
    }
    Ok((a, b))
}

/// The case file of thickness `h` (mm) next to `case`: the `NUMBERmm` token of its file name
/// replaced (`quarter-1.27mm.toml` -> `quarter-0.8mm.toml`).
pub fn case_for_thickness(case: &Path, h: &str) -> Result<PathBuf> {
    let name = case.file_name().and_then(|n| n.to_str()).context("the case path has no file name")?;
    let Some(end) = name.find("mm") else {
        bail!("{}: --thicknesses needs a case named like `quarter-1.27mm.toml`", case.display());
    };
    let start = name[..end].rfind(|c: char| !(c.is_ascii_digit() || c == '.')).map(|i| i + 1).unwrap_or(0);
    if start == end {
        bail!("{}: --thicknesses needs a case named like `quarter-1.27mm.toml`", case.display());
    }
    let path = case.with_file_name(format!("{}{}{}", &name[..start], h, &name[end..]));
    if !path.exists() {
        bail!("{}: no case for thickness {h} mm", path.display());
    }
    Ok(path)
}

/// The plate thickness (mm) in a case's file name, if it has one.
pub fn thickness_of(case: &Path) -> Option<f64> {
    let name = case.file_name()?.to_str()?;
    let end = name.find("mm")?;
    let start = name[..end].rfind(|c: char| !(c.is_ascii_digit() || c == '.')).map(|i| i + 1).unwrap_or(0);
    name[start..end].parse().ok()
}

/// Options shared by the campaign commands.
#[derive(Clone, Debug, Default)]
pub struct Launcher {
    /// The otm-var binary.
    pub program: PathBuf,
    pub jobs: usize,
    pub threads_per_job: usize,
    pub keep_going: bool,
    pub quiet: bool,
    /// Rounds as Slurm array jobs instead of local child processes.
    pub slurm: Option<super::slurm::SlurmOptions>,
    /// Campaign directories whose finished runs are taken instead of running them again
    /// (`--reuse`).
    pub reuse: Vec<PathBuf>,
    /// Each run also checkpoints every this many wall seconds (`--checkpoint-every`), so that
    /// a run killed without warning resumes from its last checkpoint instead of starting again.
    pub checkpoint_every: Option<f64>,
}

impl Launcher {
    /// How a task of a Slurm round runs its run: as one local job would.
    pub fn for_round(round: &super::slurm::Round) -> Self {
        Launcher {
            program: round.program.clone(),
            jobs: 1,
            threads_per_job: round.threads,
            keep_going: round.keep_going,
            checkpoint_every: round.checkpoint_every,
            ..Default::default()
        }
    }

    /// Run `specs` (at most `jobs` at a time), skipping finished runs and resuming interrupted
    /// ones; returns each run's record in the order given.
    pub fn run_all(&self, specs: &[RunSpec]) -> Result<Vec<RunRecord>> {
        for spec in specs.iter().filter(|s| !self.reuse.is_empty() && !finished(s)) {
            if let Some(from) = super::run_state::reusable(spec, self.keep_going, &self.reuse)? {
                super::run_state::take_run(&from, &spec.directory)?;
                if !self.quiet {
                    eprintln!(
                        "otm-var: {} is the finished run {}: taken, not run again",
                        spec.directory.display(),
                        from.display()
                    );
                }
            }
        }
        if let Some(slurm) = &self.slurm {
            return self.run_all_on_slurm(slurm, specs);
        }
        use std::sync::Mutex;
        let next = Mutex::new(0usize);
        let failures: Mutex<Vec<String>> = Mutex::new(Vec::new());
        std::thread::scope(|scope| {
            for _ in 0..self.jobs.max(1) {
                scope.spawn(|| loop {
                    let i = {
                        let mut n = next.lock().expect("no poisoned lock");
                        let i = *n;
                        *n += 1;
                        i
                    };
                    let Some(spec) = specs.get(i) else { break };
                    if let Err(e) = self.run_one(spec) {
                        failures.lock().expect("no poisoned lock").push(format!("{}: {e:#}", spec.directory.display()));
                    }
                });
            }
        });
        let failures = failures.into_inner().expect("no poisoned lock");
        if let Some(first) = failures.first() {
            bail!("{} run(s) could not be started or resumed; first: {first}", failures.len());
        }
        specs.iter().map(read_record).collect()
    }

    /// The round as one Slurm array job: every run not finished yet is a task (an interrupted
    /// one is resumed by its task); then every record, or the runs that did not finish.
    fn run_all_on_slurm(&self, slurm: &super::slurm::SlurmOptions, specs: &[RunSpec]) -> Result<Vec<RunRecord>> {
        use super::slurm::{check_round, run_round, wait_for_earlier_rounds, Round};
        let directories: Vec<PathBuf> = specs.iter().filter(|s| !finished(s)).map(|s| s.directory.clone()).collect();
        wait_for_earlier_rounds(slurm, &directories)?;
        let unfinished: Vec<&RunSpec> = specs.iter().filter(|s| !finished(s)).collect();
        if !unfinished.is_empty() {
            let round = Round {
                program: self.program.clone(),
                threads: self.threads_per_job,
                keep_going: self.keep_going,
                checkpoint_every: self.checkpoint_every,
                runs: unfinished.iter().map(|s| (*s).clone()).collect(),
            };
            run_round(slurm, round)?;
            check_round(&slurm.campaign, &specs.iter().map(|s| s.directory.clone()).collect::<Vec<_>>())?;
        }
        specs.iter().map(read_record).collect()
    }

    /// Run one spec unless its directory already holds a finished run (an interrupted one is
    /// resumed): what a local job and a Slurm task both do.
    pub fn run_one(&self, spec: &RunSpec) -> Result<()> {
        let summary = spec.directory.join("summary.toml");
        let mut command = std::process::Command::new(&self.program);
        let state = match state_of(spec)? {
            // Killed without a summary (a session or a node ended), after a checkpoint of
            // this very run: resumed from it.
            RunState::NotRun if super::run_state::killed_after_a_checkpoint(spec, self.keep_going) => {
                RunState::Interrupted
            }
            state => state,
        };
        if let RunState::Done(status) = &state {
            if !self.quiet {
                eprintln!("otm-var: {} done ({status}), not redone", spec.directory.display());
            }
            return Ok(());
        }
        if state == RunState::Interrupted {
            if !self.quiet {
                eprintln!("otm-var: resuming {} from its checkpoint", spec.directory.display());
            }
            command.arg("resume").arg(&spec.directory);
        } else {
            if let RunState::Unsettled(why) = &state {
                if !self.quiet {
                    eprintln!("otm-var: {}: {why}: run again", spec.directory.display());
                }
            }
            command.arg("run").arg(&spec.case);
            if let Some(level) = &spec.level {
                command.arg("--level").arg(level);
            }
            for o in &spec.overrides {
                command.arg("--set").arg(o);
            }
            command.arg("--out").arg(&spec.directory);
            // A directory without a summary holds at most a run killed before its end:
            // start again.
            command.arg("--force");
            if self.keep_going {
                command.arg("--keep-going");
            }
        }
        command.arg("--threads").arg(self.threads_per_job.to_string()).arg("--quiet");
        if let Some(seconds) = self.checkpoint_every {
            command.arg("--checkpoint-every").arg(seconds.to_string());
        }
        if !self.quiet {
            eprintln!("otm-var: running {} ...", spec.directory.display());
        }
        let output = command.output().with_context(|| format!("starting {}", self.program.display()))?;
        if !summary.exists() {
            bail!("the run wrote no summary: {}", String::from_utf8_lossy(&output.stderr).trim());
        }
        if !self.quiet {
            eprintln!("otm-var: {} finished ({})", spec.directory.display(), status_of(&summary)?);
        }
        Ok(())
    }
}

/// The records of the `specs` whose runs have finished, the others named on stderr and left
/// out (`sweep --finished-only`: the partial table of a stopped campaign); an error if none has.
pub fn finished_records(specs: &[RunSpec]) -> Result<Vec<RunRecord>> {
    let (done, left): (Vec<&RunSpec>, Vec<&RunSpec>) = specs.iter().partition(|s| finished(s));
    for spec in left {
        eprintln!("otm-var: {}: not finished, left out (--finished-only)", spec.directory.display());
    }
    if done.is_empty() {
        bail!("no finished run to report (--finished-only)");
    }
    done.into_iter().map(read_record).collect()
}

/// The record of a finished run from its summary.toml.
pub fn read_record(spec: &RunSpec) -> Result<RunRecord> {
    let path = spec.directory.join("summary.toml");
    let t = read_summary(&path)?;
    let b = t
        .get("ballistics")
        .and_then(|b| b.as_table())
        .with_context(|| format!("{}: no [ballistics] table (bodies `projectile` and `plate`?)", path.display()))?;
    let num =
        |table: &toml::Table, key: &str| table.get(key).and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)));
    let projectile_mass = t
        .get("bodies")
        .and_then(|b| b.get("projectile"))
        .and_then(|p| p.get("mass"))
        .and_then(|m| m.as_float())
        .unwrap_or(f64::NAN)
        * num(b, "symmetry_factor").unwrap_or(1.0);
    let outcome = b.get("outcome").and_then(|v| v.as_str()).unwrap_or("");
    Ok(RunRecord {
        thickness_mm: thickness_of(&spec.case).unwrap_or(f64::NAN),
        impact_speed: spec.impact_speed,
        residual_velocity: num(b, "residual_velocity").unwrap_or(f64::NAN),
        perforated: b.get("perforated").and_then(|v| v.as_bool()).unwrap_or(false),
        perforation_area: num(b, "perforation_area").unwrap_or(f64::NAN),
        plug_mass: num(b, "plug_mass").unwrap_or(f64::NAN),
        projectile_mass,
        peak_temperature: num(b, "peak_temperature").unwrap_or(f64::NAN),
        nodes: t.get("nodes").and_then(|v| v.as_integer()).unwrap_or(0),
        material_points: t.get("material_points").and_then(|v| v.as_integer()).unwrap_or(0),
        wall_time: num(&t, "wall_time").unwrap_or(f64::NAN),
        kept_going_failures: t.get("kept_going_failures").and_then(|v| v.as_integer()).unwrap_or(0),
        unsupported_points: t.get("unsupported_points").and_then(|v| v.as_integer()).unwrap_or(0),
        open_area: num(b, "open_area").unwrap_or(f64::NAN),
        outcome: outcome.to_string(),
        settled: b.get("settled").and_then(|v| v.as_bool()).unwrap_or(outcome == "perforated" || outcome == "stopped"),
        status: t.get("status").and_then(|s| s.as_str()).unwrap_or("unknown").to_string(),
        directory: spec.directory.display().to_string(),
    })
}

/// Write records as CSV (atomically).
pub fn write_records(path: &Path, records: &[RunRecord]) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in records {
        w.serialize(r).context("serialising a record")?;
    }
    let bytes = w.into_inner().context("finishing the CSV")?;
    crate::io::write_atomic(path, &bytes).with_context(|| format!("{}: cannot write", path.display()))
}

/// Read a sweep's CSV.
pub fn read_records(path: &Path) -> Result<Vec<RunRecord>> {
    let mut r = csv::Reader::from_path(path).with_context(|| format!("{}: cannot read", path.display()))?;
    r.deserialize()
        .enumerate()
        .map(|(i, row)| row.with_context(|| format!("{}: row {}", path.display(), i + 2)))
        .collect()
}

/// The speeds above a ballistic limit that `--above-limits` adds (m/s).
pub const ABOVE_LIMIT: [f64; 4] = [7.5, 15.0, 22.5, 30.0];

/// A row of a `ballistic-limit.csv`: the bisection's estimate and the fastest speed that did
/// not perforate (m/s).
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
pub struct Limit {
    pub thickness_mm: f64,
    pub ballistic_limit: f64,
    pub not_perforating: f64,
}

/// The rows of a `ballistic-limit.csv`.
pub fn read_limits(path: &Path) -> Result<Vec<Limit>> {
    let mut r = csv::Reader::from_path(path).with_context(|| format!("{}: cannot read", path.display()))?;
    r.deserialize()
        .enumerate()
        .map(|(i, row)| {
            let row: Limit = row.with_context(|| format!("{}: row {}", path.display(), i + 2))?;
            let positive = |v: f64| v > 0.0 && v.is_finite();
            if !(positive(row.ballistic_limit) && positive(row.not_perforating)) {
                bail!(
                    "{}: row {}: ballistic_limit and not_perforating must be positive and finite",
                    path.display(),
                    i + 2
                );
            }
            Ok(row)
        })
        .collect()
}

/// The speed as it appears in directory names: `V300`, `V262.5`.
pub fn speed_label(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    format!("V{s}")
}

/// A bracket of the ballistic limit: the fastest speed that did not perforate and the slowest
/// that did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bracket {
    pub not_perforating: f64,
    pub perforating: f64,
}

impl Bracket {
    /// The estimate: the bracket's midpoint.
    pub fn limit(&self) -> f64 {
        0.5 * (self.not_perforating + self.perforating)
    }
}

/// Bisection on perforation over `[lo, hi]` until the bracket is narrower than `tolerance`,
/// one impact at a time: `lo` must not perforate and `hi` must. As a state, so that the
/// bisections of several thicknesses advance together, one round of runs per step (a Slurm
/// array, or the local jobs).
#[derive(Clone, Debug)]
pub struct Bisection {
    lo: f64,
    hi: f64,
    tolerance: f64,
    phase: Phase,
}

#[derive(Clone, Copy, Debug)]
enum Phase {
    Low,
    High,
    Narrowing(Bracket),
}

impl Bisection {
    pub fn new(lo: f64, hi: f64, tolerance: f64) -> Result<Self> {
        if !(tolerance > 0.0) {
            bail!("--tolerance must be positive");
        }
        Ok(Self { lo, hi, tolerance, phase: Phase::Low })
    }

    /// The impact speed to run next; `None` once the bracket is narrow enough.
    pub fn next_speed(&self) -> Option<f64> {
        match self.phase {
            Phase::Low => Some(self.lo),
            Phase::High => Some(self.hi),
            Phase::Narrowing(b) if b.perforating - b.not_perforating > self.tolerance => Some(b.limit()),
            Phase::Narrowing(_) => None,
        }
    }

    /// Record whether the run at [`Self::next_speed`] perforated.
    pub fn observe(&mut self, perforated: bool) -> Result<()> {
        self.phase = match self.phase {
            Phase::Low if perforated => {
                bail!("the low end {} m/s already perforates: the ballistic limit is below the range", self.lo)
            }
            Phase::Low => Phase::High,
            Phase::High if !perforated => {
                bail!("the high end {} m/s does not perforate: the ballistic limit is above the range", self.hi)
            }
            Phase::High => Phase::Narrowing(Bracket { not_perforating: self.lo, perforating: self.hi }),
            Phase::Narrowing(mut b) => {
                let mid = b.limit();
                if perforated {
                    b.perforating = mid;
                } else {
                    b.not_perforating = mid;
                }
                Phase::Narrowing(b)
            }
        };
        Ok(())
    }

    /// The bracket, once the ends are confirmed.
    pub fn bracket(&self) -> Option<Bracket> {
        match self.phase {
            Phase::Narrowing(b) => Some(b),
            _ => None,
        }
    }
}

/// [`Bisection`] to the end with `perforates` running (or looking up) one impact at a time.
pub fn bisect(lo: f64, hi: f64, tolerance: f64, mut perforates: impl FnMut(f64) -> Result<bool>) -> Result<Bracket> {
    let mut b = Bisection::new(lo, hi, tolerance)?;
    while let Some(v) = b.next_speed() {
        b.observe(perforates(v)?)?;
    }
    Ok(b.bracket().expect("both ends observed"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bisection_brackets_a_synthetic_limit() {
        let limit = 187.3;
        let mut calls = Vec::new();
        let b = bisect(100.0, 400.0, 5.0, |v| {
            calls.push(v);
            Ok(v >= limit)
        })
        .unwrap();
        assert!(b.not_perforating < limit && limit <= b.perforating, "{b:?}");
        assert!(b.perforating - b.not_perforating <= 5.0);
        // 300 / 2^6 = 4.7 <= 5: the two ends and six bisections.
        assert_eq!(calls.len(), 8, "{calls:?}");
        assert!(bisect(200.0, 400.0, 5.0, |v| Ok(v >= limit)).is_err(), "the low end perforates");
        assert!(bisect(100.0, 150.0, 5.0, |v| Ok(v >= limit)).is_err(), "the high end does not");
    }

    #[test]
    fn speeds_thicknesses_and_labels_parse() {
        assert_eq!(parse_speeds("150:400:50").unwrap(), vec![150.0, 200.0, 250.0, 300.0, 350.0, 400.0]);
        assert_eq!(parse_speeds("100,250").unwrap(), vec![100.0, 250.0]);
        assert!(parse_speeds("400:150:50").is_err());
        assert_eq!(parse_range("100:400").unwrap(), (100.0, 400.0));
        assert_eq!(speed_label(262.5), "V262.5");
        assert_eq!(speed_label(300.0), "V300");
        assert_eq!(thickness_of(Path::new("cases/ballistics/quarter-1.27mm.toml")), Some(1.27));
    }
}
