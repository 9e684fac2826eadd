//! The case file (shared/CASE_FORMAT.md): strict parsing, `--set` and `--level` overrides, and
//! a validation pass whose every error names the file, the key path and its line.
//!
//! Parsing is in three passes: the TOML text is read into a table (syntax errors carry their
//! line); level and command-line overrides edit that table; serde with `deny_unknown_fields`
//! turns it into [`Case`] (unknown keys and wrong types carry their key path, whose line we
//! find again in the spanned document); then [`Case::validate`] checks physics and
//! cross-references.

mod keys;
mod schema;
mod validate;

pub use schema::*;

use crate::kinematics::discretisation::Discretisation;
use keys::{line_of, locate, render, Segment};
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

    /// Parse case text; `path` names it in errors. Every level of the case is checked too
    /// (applied over the case, with the overrides), so a mistake inside `[levels.*]` is found
    /// whichever level is asked for, or none, and named by its level and line.
    pub fn from_text(
        text: String,
        path: PathBuf,
        directory: PathBuf,
        level: Option<&str>,
        overrides: &[Override],
    ) -> Result<Self, CaseError> {
        let base = Self::parse(text.clone(), path.clone(), directory.clone(), None, overrides)?;
        let mut chosen = None;
        for (name, table) in &base.case.levels {
            let with_level = Self::parse(text.clone(), path.clone(), directory.clone(), Some(name), overrides)
                .map_err(|e| base.level_error(name, table, e))?;
            if level == Some(name.as_str()) {
                chosen = Some(with_level);
            }
        }
        match (level, chosen) {
            (None, _) => Ok(base),
            (Some(_), Some(loaded)) => Ok(loaded),
            // An unknown level: its parse names the levels there are.
            (Some(level), None) => Self::parse(text, path, directory, Some(level), overrides),
        }
    }

    /// An error of the case with level `name` applied, which the case alone does not have:
    /// the level's doing, named by the level and the line of its override of that key (or of
    /// the level).
    fn level_error(&self, name: &str, table: &toml::Table, e: CaseError) -> CaseError {
        if e.key.starts_with("levels.") {
            return e;
        }
        let mut leaves = Vec::new();
        flatten(table, String::new(), &mut leaves);
        let last = |k: &str| k.rsplit(['.', ']']).next().unwrap_or_default().to_string();
        let culprit = leaves.iter().find(|o| last(&o.path) == last(&e.key));
        let level = [Segment::Key("levels".into()), Segment::Key(name.into())];
        let line = culprit
            .and_then(|o| {
                let quoted = [level[0].clone(), level[1].clone(), Segment::Key(o.path.clone())];
                let nested: Vec<Segment> =
                    level.iter().cloned().chain(o.path.split('.').map(|k| Segment::Key(k.into()))).collect();
                locate(&self.text, &quoted).or_else(|| locate(&self.text, &nested))
            })
            .or_else(|| locate(&self.text, &level));
        CaseError {
            file: e.file,
            key: match culprit {
                Some(o) => format!("levels.{name}.{}", o.path),
                None => format!("levels.{name}"),
            },
            line,
            reason: format!("with level `{name}`, key `{}`: {}", e.key, e.reason),
        }
    }

    /// A case error at a dotted key path (`boundary[0].where`), with the line it stands on.
    pub fn error_at(&self, key: &str, reason: String) -> CaseError {
        let mut path = Vec::new();
        for part in key.split('.') {
            let mut pieces = part.split('[');
            if let Some(k) = pieces.next().filter(|k| !k.is_empty()) {
                path.push(Segment::Key(k.into()));
            }
            path.extend(pieces.filter_map(|i| i.trim_end_matches(']').parse().ok()).map(Segment::Index));
        }
        CaseError { file: self.path.display().to_string(), key: key.into(), line: locate(&self.text, &path), reason }
    }

    fn parse(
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

impl Discretisation {
    /// Discretise every body of a case, in file order; a generator's error becomes the case
    /// error of the body's geometry.
    pub fn from_case(loaded: &LoadedCase) -> Result<Self, CaseError> {
        let mut d = Self::default();
        for (i, body) in loaded.case.bodies.iter().enumerate() {
            let cloud = crate::kinematics::discretisation::discretise(
                &body.geometry,
                body.spacing,
                body.cells,
                &loaded.directory,
            )
            .map_err(|e| loaded.error_at(&format!("bodies[{i}].geometry"), format!("body `{}`: {e}", body.name)))?;
            let density = loaded.case.materials[loaded.material_of(body)].density;
            d.push_body(&body.name, cloud, density);
        }
        loaded.check_radii(&d)?;
        Ok(d)
    }
}

impl LoadedCase {
    /// Radii against the bodies: a contact radius or a fracture ball beyond the size of all
    /// the bodies together describes nothing and makes every material point a neighbour of
    /// every node or point (a run that never ends, or exhausts memory through the mirror
    /// images of a slab); a contact radius beyond the max-ent support of the coarsest spacing
    /// adds only nodes whose shape functions are below the cut-off.
    fn check_radii(&self, d: &Discretisation) -> Result<(), CaseError> {
        let (lo, hi) = d.node_position.iter().chain(&d.point_position).fold(
            (nalgebra::Vector3::repeat(f64::INFINITY), nalgebra::Vector3::repeat(f64::NEG_INFINITY)),
            |(lo, hi), x| (lo.inf(x), hi.sup(x)),
        );
        let size = (hi - lo).norm();
        if !size.is_finite() {
            return Ok(());
        }
        let coarsest = d.point_spacing.iter().map(|h| h.max()).fold(0.0, f64::max);
        let support = crate::kinematics::shape_functions::scaled_neighbourhood_radius(
            self.case.solver.gamma,
            self.case.solver.lme_tolerance,
        ) * coarsest;
        let radius = self.case.contact.radius;
        if radius > size.min(support) {
            return Err(self.error_at(
                "contact.radius",
                format!(
                    "{radius:e} m is beyond {} ({:.3e} m): nodes that far carry no weight in a material point's shape functions",
                    if support < size { "the max-ent support of the coarsest spacing" } else { "the size of the bodies" },
                    size.min(support)
                ),
            ));
        }
        if let Some(epsilon) =
            self.case.fracture.epsilon.filter(|_| self.case.fracture.model == FractureModel::Eigenerosion)
        {
            if epsilon > size {
                return Err(self.error_at(
                    "fracture.epsilon",
                    format!("{epsilon:e} m is beyond the size of the bodies ({size:.3e} m): the ball would hold every material point"),
                ));
            }
        }
        Ok(())
    }
}
