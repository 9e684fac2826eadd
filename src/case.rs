//! The case file (shared/CASE_FORMAT.md): strict parsing, `--set` and `--level` overrides, and
//! a validation pass whose every error names the file, the key path and its line.
//!
//! Parsing is in three passes: the TOML text is read into a table (syntax errors carry their
//! line); level and command-line overrides edit that table; serde with `deny_unknown_fields`
//! turns it into [`Case`] (unknown keys and wrong types carry their key path, whose line we
//! find again in the spanned document); then [`Case::validate`] checks physics and
//! cross-references.

use crate::discretisation::{CellKind, Geometry};
use crate::neighbourhoods::SearchBackend;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

/// A case error: where (file, key path, line) and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub struct CaseError {
    pub file: String,
    /// Dotted key path, `bodies[1].spacing`; empty for whole-file errors.
    pub key: String,
    pub line: Option<usize>,
    pub reason: String,
}

impl fmt::Display for CaseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if !self.key.is_empty() {
            write!(f, ": key `{}`", self.key)?;
        }
        write!(f, ": {}", self.reason)
    }
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    #[default]
    Explicit,
    Variational,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum TimeStepRule {
    #[default]
    Cfl,
    Energy,
    Fixed,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub name: String,
    pub end_time: f64,
    pub output_interval: f64,
    #[serde(default)]
    pub mode: Mode,
    /// Body force per unit mass (m/s^2), e.g. `[0, 0, -9.81]`.
    #[serde(default)]
    pub gravity: [f64; 3],
}

fn default_cfl() -> f64 {
    0.3
}
fn default_gamma() -> f64 {
    1.8
}
fn default_lme_tolerance() -> f64 {
    1e-6
}
fn default_one() -> u64 {
    1
}
fn default_newton_tolerance() -> f64 {
    1e-10
}
fn default_newton_iterations() -> u64 {
    25
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SolverSection {
    #[serde(default)]
    pub time_step: TimeStepRule,
    #[serde(default = "default_cfl")]
    pub cfl: f64,
    pub dt: Option<f64>,
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    #[serde(default = "default_lme_tolerance")]
    pub lme_tolerance: f64,
    #[serde(default = "default_one")]
    pub reconnect_every: u64,
    #[serde(default = "default_newton_tolerance")]
    pub newton_tolerance: f64,
    #[serde(default = "default_newton_iterations")]
    pub max_newton_iterations: u64,
    #[serde(default)]
    pub threads: u64,
    /// Spatial index for neighbourhoods: "cell-list" (default) or "r-tree".
    #[serde(default)]
    pub search: SearchBackend,
    /// How nodal velocities are rebuilt after reconnection (see `VelocityTransfer`).
    #[serde(default)]
    pub velocity_transfer: VelocityTransfer,
    /// The variational mode's linear solver (see `LinearSolver`).
    #[serde(default)]
    pub linear_solver: LinearSolver,
    /// `velocity_transfer = "flip"`: the FLIP share of the material points' new velocities,
    /// the rest the interpolated (PIC) ones, `v_p = theta (v_p + N dv) + (1 - theta) N v`.
    #[serde(default = "default_one_f64")]
    pub flip_fraction: f64,
}

fn default_one_f64() -> f64 {
    1.0
}

/// How the variational mode solves for the Newton increment **(ours, configurable)**.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolver {
    /// faer's sparse Cholesky with the symbolic analysis kept between reconnections, sparse LU
    /// when the tangent is not positive definite. Exact; its cost grows like N^2 in 3-D.
    #[default]
    Direct,
    /// Conjugate gradients with the nodes' 3x3 diagonal blocks as preconditioner. A dynamic
    /// step's tangent `M/h + c K` is dominated by the mass at moderate steps, so the iterations
    /// hardly grow with N and the cost grows like N; an indefinite tangent fails the Newton
    /// step, which is then cut.
    Cg,
}

/// Nodal velocities after reconnection **(ours, configurable)**. All three conserve linear
/// momentum; they differ in what the material points' velocities are and in how the nodal
/// field is rebuilt from them.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityTransfer {
    /// METHOD 4 literally: `v_p = sum_a N_a v_a` (interpolated), then the mass-weighted
    /// average `v_a = sum_p m_p v_p N_a / m_a`. Damps every non-constant velocity field at
    /// each reconnection (rigid rotation included).
    Pic,
    /// Material points carry their velocity and receive the nodal increments,
    /// `v_p += sum_a N_a (v_a^{k+1} - v_a^k)`; then the mass-weighted average.
    Flip,
    /// `v_p` interpolated as in `pic`, then the consistent-mass L2 projection onto the new
    /// nodal basis (conjugate gradients): exact for rigid motions and linear fields.
    #[default]
    Projection,
}

impl Default for SolverSection {
    fn default() -> Self {
        toml::Table::new().try_into().expect("defaults deserialise")
    }
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum MaterialModel {
    Hencky,
    NeoHookean,
    J2Thermoviscoplastic,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum UpdateRoute {
    #[default]
    Newton,
    Clarabel,
}

/// Mie-Grueneisen equation of state with a linear `Us = c0 + s up` Hugoniot.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EosCard {
    pub model: String,
    pub c0: f64,
    pub s: f64,
    pub gamma0: f64,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialCard {
    pub name: String,
    pub model: MaterialModel,
    pub density: f64,
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    pub yield_stress: Option<f64>,
    pub reference_plastic_strain: Option<f64>,
    pub hardening_exponent: Option<f64>,
    pub reference_strain_rate: Option<f64>,
    pub rate_sensitivity_exponent: Option<f64>,
    pub specific_heat: Option<f64>,
    pub reference_temperature: Option<f64>,
    pub melting_temperature: Option<f64>,
    pub thermal_softening_exponent: Option<f64>,
    pub taylor_quinney: Option<f64>,
    pub eos: Option<EosCard>,
    #[serde(default)]
    pub update: UpdateRoute,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BodyCard {
    pub name: String,
    pub material: String,
    pub geometry: Geometry,
    pub spacing: f64,
    #[serde(default)]
    pub velocity: [f64; 3],
    #[serde(default)]
    pub angular_velocity: [f64; 3],
    /// Initial temperature (K); default 298 K.
    pub temperature: Option<f64>,
    /// Cells carrying the material points of structured kinds.
    #[serde(default)]
    pub cells: CellKind,
    /// Initial velocity gradient `L` (rows): the initial velocity is
    /// `v0 + omega x (x - c) + L (x - c)`, `c` the centre of mass (homogeneous loading
    /// states, expanding rings) **(ours)**.
    pub velocity_gradient: Option<[[f64; 3]; 3]>,
    /// Material points whose reference position lies in this box start failed (pre-cracks).
    pub initially_failed: Option<BoxRegion>,
}

/// An axis-aligned box `min <= x <= max`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoxRegion {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl BoxRegion {
    pub fn contains(&self, x: &[f64; 3]) -> bool {
        (0..3).all(|i| x[i] >= self.min[i] && x[i] <= self.max[i])
    }
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlaneSelector {
    pub point: [f64; 3],
    pub normal: [f64; 3],
}

/// Region selector of a boundary condition: one coordinate bound or a plane.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Region {
    pub x_min: Option<f64>,
    pub x_max: Option<f64>,
    pub y_min: Option<f64>,
    pub y_max: Option<f64>,
    pub z_min: Option<f64>,
    pub z_max: Option<f64>,
    pub plane: Option<PlaneSelector>,
    /// Distance within which a node counts as on the selector (default: 1e-6 of the body size).
    pub tolerance: Option<f64>,
}

impl Region {
    /// The selector as a plane `(point, unit normal)`.
    pub fn plane(&self) -> Option<([f64; 3], [f64; 3])> {
        let axis = |i: usize, v: f64| {
            let mut p = [0.0; 3];
            let mut n = [0.0; 3];
            p[i] = v;
            n[i] = 1.0;
            (p, n)
        };
        let bounds = [self.x_min, self.x_max, self.y_min, self.y_max, self.z_min, self.z_max];
        if let Some((k, v)) = bounds.iter().enumerate().find_map(|(k, v)| v.map(|v| (k, v))) {
            return Some(axis(k / 2, v));
        }
        self.plane.as_ref().map(|p| {
            let norm = (p.normal[0].powi(2) + p.normal[1].powi(2) + p.normal[2].powi(2)).sqrt();
            (p.point, p.normal.map(|c| c / norm))
        })
    }
}

#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Component {
    X,
    Y,
    Z,
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BoundaryCard {
    pub body: String,
    #[serde(rename = "where")]
    pub region: Region,
    #[serde(default)]
    pub fix: Vec<Component>,
    #[serde(default)]
    pub symmetry: bool,
    /// A rigid, fixed, frictionless wall on the selected plane (**ours**, beyond
    /// CASE_FORMAT): no node of the body may cross it, wherever it comes from (a Taylor rod's
    /// rim folding onto the anvil), not only the nodes on the plane at the start.
    #[serde(default)]
    pub wall: bool,
    /// Velocity the `fix`ed components are held at (default zero): loading by prescribed
    /// boundary velocity.
    pub velocity: Option<[f64; 3]>,
}

#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ContactSection {
    #[serde(default)]
    pub radius: f64,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum FractureModel {
    #[default]
    None,
    Eigenerosion,
}

#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
pub enum FractureEnergy {
    #[default]
    #[serde(rename = "free")]
    Free,
    #[serde(rename = "free+dissipated")]
    FreePlusDissipated,
}

#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FractureSection {
    #[serde(default)]
    pub model: FractureModel,
    pub epsilon: Option<f64>,
    pub constant: Option<f64>,
    #[serde(default)]
    pub energy: FractureEnergy,
    #[serde(default)]
    pub critical_energy_release_rate: BTreeMap<String, f64>,
}

/// Fields a VTK frame may carry.
pub const OUTPUT_FIELDS: [&str; 9] =
    ["velocity", "displacement", "stress", "plastic_strain", "temperature", "failed", "body", "volume", "energy"];

fn default_fields() -> Vec<String> {
    ["velocity", "stress", "plastic_strain", "temperature", "failed", "body"].map(String::from).to_vec()
}

#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OutputSection {
    pub directory: Option<String>,
    #[serde(default = "default_fields")]
    pub fields: Vec<String>,
    /// Simulated time between checkpoints (s); none by default (a checkpoint is still
    /// written on SIGINT/SIGTERM).
    pub checkpoint_interval: Option<f64>,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self { directory: None, fields: default_fields(), checkpoint_interval: None }
    }
}

/// A whole case, as written in the file (after overrides).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Case {
    pub run: RunSection,
    #[serde(default)]
    pub solver: SolverSection,
    pub materials: Vec<MaterialCard>,
    pub bodies: Vec<BodyCard>,
    #[serde(default)]
    pub boundary: Vec<BoundaryCard>,
    #[serde(default)]
    pub contact: ContactSection,
    #[serde(default)]
    pub fracture: FractureSection,
    #[serde(default)]
    pub output: OutputSection,
    /// Named resolution levels: tables of dotted-path overrides.
    #[serde(default)]
    pub levels: BTreeMap<String, toml::Table>,
}

/// A case with where it came from.
#[derive(Clone, Debug)]
pub struct LoadedCase {
    pub case: Case,
    pub path: PathBuf,
    /// Directory relative paths in the case resolve against.
    pub directory: PathBuf,
    text: String,
}

/// One `PATH=VALUE` override.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    pub path: String,
    pub value: toml::Value,
}

impl Override {
    /// Parse `PATH=VALUE` where VALUE is TOML (a bare word is taken as a string).
    pub fn parse(text: &str) -> Result<Self, String> {
        let (path, value) =
            text.split_once('=').ok_or_else(|| format!("override `{text}` is not of the form PATH=VALUE"))?;
        let (path, value) = (path.trim(), value.trim());
        if path.is_empty() {
            return Err(format!("override `{text}` has an empty key path"));
        }
        let parsed = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .map(|mut t| t.remove("v").expect("key v"))
            .or_else(|_| {
                if value.chars().all(|c| c.is_alphanumeric() || "-_+.".contains(c)) {
                    Ok(toml::Value::String(value.into()))
                } else {
                    Err(())
                }
            })
            .map_err(|_| format!("override `{text}`: `{value}` is not a TOML value"))?;
        Ok(Self { path: path.to_string(), value: parsed })
    }
}

/// Path segments of a key inside the document.
#[derive(Clone, Debug, PartialEq)]
enum Segment {
    Key(String),
    Index(usize),
}

fn render(path: &[Segment]) -> String {
    let mut s = String::new();
    for seg in path {
        match seg {
            Segment::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Segment::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

/// Line (1-based) of byte `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|&b| b == b'\n').count() + 1
}

/// Line of the deepest existing prefix of `path` in the spanned document.
fn locate(text: &str, path: &[Segment]) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    let doc = DeTable::parse(text).ok()?;
    let mut span = None;
    let mut value: Option<&DeValue> = None;
    let mut table: Option<&DeTable> = Some(doc.get_ref());
    for seg in path {
        match seg {
            Segment::Key(k) => {
                let t = table?;
                let (key, v) = t.iter().find(|(key, _)| key.get_ref().as_ref() == k.as_str())?;
                span = Some(key.span());
                value = Some(v.get_ref());
            }
            Segment::Index(i) => {
                let array = value?.as_array()?;
                let v = array.get(*i)?;
                span = Some(v.span());
                value = Some(v.get_ref());
            }
        }
        table = value.and_then(|v| v.as_table());
    }
    span.map(|s| line_of(text, s.start))
}

impl LoadedCase {
    /// Read, override and parse a case file; validation included.
    pub fn load(path: &Path, level: Option<&str>, overrides: &[Override]) -> Result<Self, CaseError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| CaseError {
            file: file.clone(),
            key: String::new(),
            line: None,
            reason: format!("cannot read: {e}"),
        })?;
        let directory = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::from_text(text, path.to_path_buf(), directory, level, overrides)
    }

    /// Parse case text; `path` names it in errors.
    pub fn from_text(
        text: String,
        path: PathBuf,
        directory: PathBuf,
        level: Option<&str>,
        overrides: &[Override],
    ) -> Result<Self, CaseError> {
        let file = path.display().to_string();
        let error = |key: &str, line: Option<usize>, reason: String| CaseError {
            file: file.clone(),
            key: key.into(),
            line,
            reason,
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e: toml::de::Error| {
            let line = e.span().map(|s| line_of(&text, s.start));
            error("", line, format!("TOML syntax: {}", e.message()))
        })?;
        if let Some(level) = level {
            let levels = table.get("levels").and_then(|l| l.as_table());
            let chosen = levels.and_then(|l| l.get(level)).and_then(|l| l.as_table()).cloned().ok_or_else(|| {
                let known: Vec<String> = levels.map(|l| l.keys().cloned().collect()).unwrap_or_default();
                error(
                    "levels",
                    locate(&text, &[Segment::Key("levels".into())]),
                    format!(
                        "no level `{level}` (the case defines: {})",
                        if known.is_empty() { "none".into() } else { known.join(", ") }
                    ),
                )
            })?;
            let mut level_overrides = Vec::new();
            flatten(&chosen, String::new(), &mut level_overrides);
            for o in &level_overrides {
                apply_override(&mut table, o).map_err(|r| {
                    error(
                        &format!("levels.{level}.{}", o.path),
                        locate(&text, &[Segment::Key("levels".into()), Segment::Key(level.into())]),
                        r,
                    )
                })?;
            }
        }
        for o in overrides {
            apply_override(&mut table, o).map_err(|r| error(&o.path, None, format!("--set: {r}")))?;
        }
        let case: Case = serde_path_to_error::deserialize(table).map_err(|e| {
            let path: Vec<Segment> = e
                .path()
                .iter()
                .filter_map(|s| match s {
                    serde_path_to_error::Segment::Seq { index } => Some(Segment::Index(*index)),
                    serde_path_to_error::Segment::Map { key } => Some(Segment::Key(key.clone())),
                    _ => None,
                })
                .collect();
            error(&render(&path), locate(&text, &path), e.inner().message().to_string())
        })?;
        let loaded = Self { case, path, directory, text };
        loaded.case.validate().map_err(|(path, reason)| error(&render(&path), locate(&loaded.text, &path), reason))?;
        Ok(loaded)
    }

    /// Index of the material card a body uses (validated to exist).
    pub fn material_of(&self, body: &BodyCard) -> usize {
        self.case.materials.iter().position(|m| m.name == body.material).expect("validated")
    }
}

/// Dotted-path leaves of a table (a level's overrides).
fn flatten(table: &toml::Table, prefix: String, out: &mut Vec<Override>) {
    for (k, v) in table {
        let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
        match v {
            toml::Value::Table(t) => flatten(t, path, out),
            _ => out.push(Override { path, value: v.clone() }),
        }
    }
}

/// Set `o.path` in `table`. Arrays of tables (bodies, materials, boundary) are addressed by
/// the `name` of an entry or by index, which must exist. Keys and tables may be new only if the
/// schema knows them (checked when the table is deserialised, which names the unknown key).
fn apply_override(table: &mut toml::Table, o: &Override) -> Result<(), String> {
    let segments: Vec<&str> = o.path.split('.').collect();
    let mut current = table;
    let mut i = 0;
    while i + 1 < segments.len() {
        let seg = segments[i];
        // An absent section with defaults (e.g. [solver]) is created; the schema check rejects
        // any that does not exist.
        let entry = current.entry(seg.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        current = match entry {
            toml::Value::Table(t) => t,
            toml::Value::Array(items) => {
                i += 1;
                let selector = segments[i];
                let found = match selector.parse::<usize>() {
                    Ok(index) => items.get_mut(index),
                    Err(_) => items.iter_mut().find(|item| item.get("name").and_then(|n| n.as_str()) == Some(selector)),
                };
                match found {
                    Some(toml::Value::Table(t)) => t,
                    _ => return Err(format!("no entry `{selector}` in `{seg}`")),
                }
            }
            _ => return Err(format!("`{}` is not a table", segments[..=i].join("."))),
        };
        i += 1;
    }
    let leaf = segments[segments.len() - 1];
    if i + 1 != segments.len() {
        return Err(format!("`{}` names an entry, not a key", o.path));
    }
    current.insert(leaf.to_string(), o.value.clone());
    Ok(())
}

type Invalid = (Vec<Segment>, String);

fn key(path: &[&str]) -> Vec<Segment> {
    path.iter().map(|k| Segment::Key(k.to_string())).collect()
}

fn at(array: &str, index: usize, field: &str) -> Vec<Segment> {
    vec![Segment::Key(array.into()), Segment::Index(index), Segment::Key(field.into())]
}

fn positive(path: Vec<Segment>, v: f64) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err((path, format!("must be positive, got {v}")))
    }
}

impl Case {
    /// Physics and cross-reference checks; the first failure with its key path.
    fn validate(&self) -> Result<(), Invalid> {
        positive(key(&["run", "end_time"]), self.run.end_time)?;
        positive(key(&["run", "output_interval"]), self.run.output_interval)?;
        if self.run.name.is_empty() || self.run.name.contains(['/', '\\']) {
            return Err((key(&["run", "name"]), "must be a non-empty name without path separators".into()));
        }
        let s = &self.solver;
        positive(key(&["solver", "cfl"]), s.cfl)?;
        if !(0.0..=1.0).contains(&s.flip_fraction) {
            return Err((key(&["solver", "flip_fraction"]), format!("must be within [0, 1], got {}", s.flip_fraction)));
        }
        // The variational mode is implicit: its steps may exceed the explicit stable step.
        if s.cfl > 1.0 && self.run.mode == Mode::Explicit {
            return Err((
                key(&["solver", "cfl"]),
                format!("must not exceed 1 in explicit mode (the stable step), got {}", s.cfl),
            ));
        }
        if s.time_step == TimeStepRule::Fixed {
            match s.dt {
                Some(dt) => positive(key(&["solver", "dt"]), dt)?,
                None => return Err((key(&["solver", "time_step"]), "time_step = \"fixed\" needs solver.dt".into())),
            }
        }
        positive(key(&["solver", "gamma"]), s.gamma)?;
        if !(s.lme_tolerance > 0.0 && s.lme_tolerance < 1.0) {
            return Err((key(&["solver", "lme_tolerance"]), format!("must lie in (0, 1), got {}", s.lme_tolerance)));
        }
        positive(key(&["solver", "newton_tolerance"]), s.newton_tolerance)?;
        if self.materials.is_empty() {
            return Err((key(&["materials"]), "at least one [[materials]] entry is needed".into()));
        }
        for (i, m) in self.materials.iter().enumerate() {
            if self.materials[..i].iter().any(|o| o.name == m.name) {
                return Err((at("materials", i, "name"), format!("duplicate material name `{}`", m.name)));
            }
            positive(at("materials", i, "density"), m.density)?;
            positive(at("materials", i, "youngs_modulus"), m.youngs_modulus)?;
            if !(m.poisson_ratio > -1.0 && m.poisson_ratio < 0.5) {
                return Err((
                    at("materials", i, "poisson_ratio"),
                    format!("must lie in (-1, 0.5), got {}", m.poisson_ratio),
                ));
            }
            if m.model == MaterialModel::J2Thermoviscoplastic {
                let required = [
                    ("yield_stress", m.yield_stress),
                    ("reference_plastic_strain", m.reference_plastic_strain),
                    ("hardening_exponent", m.hardening_exponent),
                    ("reference_strain_rate", m.reference_strain_rate),
                    ("rate_sensitivity_exponent", m.rate_sensitivity_exponent),
                    ("specific_heat", m.specific_heat),
                    ("reference_temperature", m.reference_temperature),
                    ("melting_temperature", m.melting_temperature),
                    ("thermal_softening_exponent", m.thermal_softening_exponent),
                    ("taylor_quinney", m.taylor_quinney),
                ];
                for (name, value) in required {
                    match value {
                        None => {
                            return Err((
                                vec![Segment::Key("materials".into()), Segment::Index(i)],
                                format!("model j2-thermoviscoplastic needs `{name}`"),
                            ))
                        }
                        Some(v) => positive(at("materials", i, name), v)?,
                    }
                }
                if m.melting_temperature <= m.reference_temperature {
                    return Err((
                        at("materials", i, "melting_temperature"),
                        "must exceed reference_temperature".into(),
                    ));
                }
                if m.taylor_quinney.is_some_and(|b| b > 1.0) {
                    return Err((at("materials", i, "taylor_quinney"), "must not exceed 1".into()));
                }
            }
            if let Some(eos) = &m.eos {
                let p = |f: &str| {
                    vec![
                        Segment::Key("materials".into()),
                        Segment::Index(i),
                        Segment::Key("eos".into()),
                        Segment::Key(f.into()),
                    ]
                };
                if eos.model != "mie-gruneisen" {
                    return Err((p("model"), format!("unknown EOS model `{}` (known: mie-gruneisen)", eos.model)));
                }
                positive(p("c0"), eos.c0)?;
                positive(p("s"), eos.s)?;
                positive(p("gamma0"), eos.gamma0)?;
            }
        }
        if self.bodies.is_empty() {
            return Err((key(&["bodies"]), "at least one [[bodies]] entry is needed".into()));
        }
        for (i, b) in self.bodies.iter().enumerate() {
            if self.bodies[..i].iter().any(|o| o.name == b.name) {
                return Err((at("bodies", i, "name"), format!("duplicate body name `{}`", b.name)));
            }
            if !self.materials.iter().any(|m| m.name == b.material) {
                return Err((at("bodies", i, "material"), format!("no material named `{}`", b.material)));
            }
            positive(at("bodies", i, "spacing"), b.spacing)?;
            if let Some(t) = b.temperature {
                positive(at("bodies", i, "temperature"), t)?;
            }
            if let Some(l) = &b.velocity_gradient {
                if !l.iter().flatten().all(|c| c.is_finite()) {
                    return Err((at("bodies", i, "velocity_gradient"), "must be finite".into()));
                }
            }
            if let Some(r) = &b.initially_failed {
                if (0..3).any(|k| !(r.min[k] <= r.max[k])) {
                    return Err((at("bodies", i, "initially_failed"), "needs min <= max in every component".into()));
                }
            }
            if let Some(cells) = crate::discretisation::estimated_cells(&b.geometry, b.spacing) {
                if cells > crate::discretisation::MAX_CELLS {
                    return Err((
                        at("bodies", i, "spacing"),
                        format!(
                            "would create about {cells:.2e} material points (limit {:.1e}): increase the spacing",
                            crate::discretisation::MAX_CELLS
                        ),
                    ));
                }
            }
        }
        for (i, bc) in self.boundary.iter().enumerate() {
            if !self.bodies.iter().any(|b| b.name == bc.body) {
                return Err((at("boundary", i, "body"), format!("no body named `{}`", bc.body)));
            }
            let r = &bc.region;
            let count = [r.x_min, r.x_max, r.y_min, r.y_max, r.z_min, r.z_max].iter().filter(|v| v.is_some()).count()
                + r.plane.is_some() as usize;
            if count != 1 {
                return Err((
                    at("boundary", i, "where"),
                    format!("needs exactly one selector (x_min, ..., z_max or plane), found {count}"),
                ));
            }
            if let Some(p) = &r.plane {
                if p.normal.iter().all(|c| *c == 0.0) {
                    return Err((at("boundary", i, "where"), "plane normal must be non-zero".into()));
                }
            }
            if bc.wall && (bc.symmetry || !bc.fix.is_empty() || bc.velocity.is_some()) {
                return Err((
                    at("boundary", i, "wall"),
                    "a rigid wall takes no `fix`, `symmetry` or `velocity` (it is its own condition)".into(),
                ));
            }
            if bc.wall && self.run.mode != Mode::Explicit {
                return Err((
                    at("boundary", i, "wall"),
                    "rigid walls are explicit-only (the Newton step has no unilateral constraints); use --mode explicit"
                        .into(),
                ));
            }
            if bc.fix.is_empty() && !bc.symmetry && !bc.wall {
                return Err((
                    at("boundary", i, "fix"),
                    "a boundary condition needs `fix` components, `symmetry = true` or `wall = true`".into(),
                ));
            }
            if let Some(v) = bc.velocity {
                if bc.symmetry || bc.fix.is_empty() {
                    return Err((
                        at("boundary", i, "velocity"),
                        "a prescribed velocity needs `fix` components (and no `symmetry`)".into(),
                    ));
                }
                if !v.iter().all(|c| c.is_finite()) {
                    return Err((at("boundary", i, "velocity"), "must be finite".into()));
                }
            }
        }
        if let Some(c) = self.output.checkpoint_interval {
            positive(key(&["output", "checkpoint_interval"]), c)?;
        }
        if !(self.contact.radius.is_finite() && self.contact.radius >= 0.0) {
            return Err((key(&["contact", "radius"]), format!("must be >= 0, got {}", self.contact.radius)));
        }
        if self.fracture.model == FractureModel::Eigenerosion {
            match self.fracture.epsilon {
                Some(e) => positive(key(&["fracture", "epsilon"]), e)?,
                None => return Err((key(&["fracture"]), "eigenerosion needs `epsilon`".into())),
            }
            if let Some(c) = self.fracture.constant {
                positive(key(&["fracture", "constant"]), c)?;
            }
            for (name, gc) in &self.fracture.critical_energy_release_rate {
                if !self.materials.iter().any(|m| &m.name == name) {
                    return Err((
                        key(&["fracture", "critical_energy_release_rate"]),
                        format!("no material named `{name}`"),
                    ));
                }
                positive(key(&["fracture", "critical_energy_release_rate"]), *gc)?;
            }
        }
        for f in &self.output.fields {
            if !OUTPUT_FIELDS.contains(&f.as_str()) {
                return Err((
                    key(&["output", "fields"]),
                    format!("unknown field `{f}` (known: {})", OUTPUT_FIELDS.join(", ")),
                ));
            }
        }
        Ok(())
    }
}
