//! The mutation machinery shared by the hostile-input property tests: fragments that break
//! TOML and the schema in the ways people do, and the edits that put them into a case.

// Each test crate uses part of the machinery.
#![allow(dead_code)]

use proptest::prelude::*;

/// Fragments that break TOML and the schema in the ways people do.
pub const TOKENS: &[&str] = &[
    "=",
    "[",
    "]",
    "]]",
    "[[",
    "{",
    "}",
    "\"",
    "'",
    ",",
    "\n",
    "#",
    ".",
    "-",
    "1e999",
    "-1.0",
    "nan",
    "inf",
    "0",
    "0.0",
    "1e-300",
    "true",
    "\"hencky\"",
    "[0,0]",
    "[1,2,3,4]",
    "x = 1",
    "\n[[bodies]]\n",
    "\n[solver]\n",
    "\n[levels.coarse]\n\"bodies.plate.spacing\" = -1\n",
    "kind = \"sphere\"",
    "é",
    "\u{0}",
    "9999999999999999999999",
    // Finite but absurd magnitudes: they pass a finiteness check and break what follows.
    "1e300",
    "-1e200",
    "1e-30",
    "1e155",
    "1e-12",
];

#[derive(Clone, Debug)]
pub enum Mutation {
    Delete { at: usize, len: usize },
    Insert { at: usize, token: usize },
    ReplaceNumber { which: usize, token: usize },
    DuplicateLine { line: usize },
    SwapLines { a: usize, b: usize },
}

pub fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 1usize..12).prop_map(|(at, len)| Mutation::Delete { at, len }),
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(at, token)| Mutation::Insert { at, token }),
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(which, token)| Mutation::ReplaceNumber { which, token }),
        any::<usize>().prop_map(|line| Mutation::DuplicateLine { line }),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines { a, b }),
    ]
}

fn char_boundary(text: &str, at: usize) -> usize {
    let mut at = at % (text.len() + 1);
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    at
}

pub fn apply(text: &str, m: &Mutation) -> String {
    let mut t = text.to_string();
    match *m {
        Mutation::Delete { at, len } => {
            let start = char_boundary(&t, at);
            let end = char_boundary(&t, (start + len).min(t.len()));
            if end > start {
                t.replace_range(start..end, "");
            }
        }
        Mutation::Insert { at, token } => {
            let at = char_boundary(&t, at);
            t.insert_str(at, TOKENS[token]);
        }
        Mutation::ReplaceNumber { which, token } => {
            let numbers: Vec<(usize, usize)> = t
                .match_indices(|c: char| c.is_ascii_digit())
                .map(|(i, _)| i)
                .filter(|&i| i == 0 || !t.as_bytes()[i - 1].is_ascii_alphanumeric() && t.as_bytes()[i - 1] != b'.')
                .map(|i| {
                    (
                        i,
                        t[i..]
                            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '.' || c == '-'))
                            .map_or(t.len(), |e| i + e),
                    )
                })
                .collect();
            if !numbers.is_empty() {
                let (s, e) = numbers[which % numbers.len()];
                t.replace_range(s..e, TOKENS[token]);
            }
        }
        Mutation::DuplicateLine { line } => {
            let mut lines: Vec<&str> = t.lines().collect();
            let i = line % lines.len().max(1);
            if let Some(l) = lines.get(i).copied() {
                lines.insert(i, l);
            }
            t = lines.join("\n");
        }
        Mutation::SwapLines { a, b } => {
            let mut lines: Vec<&str> = t.lines().collect();
            let n = lines.len().max(1);
            if !lines.is_empty() {
                lines.swap(a % n, b % n);
            }
            t = lines.join("\n");
        }
    }
    t
}

/// A value put in place of a leaf of the case: absurd, degenerate or of the wrong kind, or the
/// old value scaled (which keeps most of a case plausible and moves one quantity far).
#[derive(Clone, Debug)]
pub enum Value {
    Literal(usize),
    Scale(f64),
}

/// Replacement values (TOML).
pub const VALUES: &[&str] = &[
    "0",
    "0.0",
    "-1.0",
    "1e-30",
    "1e-12",
    "1e300",
    "-1e200",
    "1e155",
    "nan",
    "inf",
    "-inf",
    "0.5",
    "2",
    "1000000",
    "\"x\"",
    "true",
    "[]",
    "[0.0, 0.0, 0.0]",
    "[1e300, 0.0, 0.0]",
    "[nan, 0.0, 0.0]",
    "[-1.0, -1.0, -1.0]",
];

/// Factors applied to a numeric leaf.
pub const SCALES: &[f64] = &[-1.0, 0.0, 1e-9, 1e-3, 0.1, 0.999_999_999, 10.0, 1e3, 1e9];

pub fn value() -> impl Strategy<Value = Value> {
    prop_oneof![(0..VALUES.len()).prop_map(Value::Literal), (0..SCALES.len()).prop_map(|i| Value::Scale(SCALES[i])),]
}

/// Every leaf of a TOML document: its path (keys, and indices into arrays of tables).
fn leaves(value: &toml::Value, path: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    match value {
        toml::Value::Table(t) => {
            for (k, v) in t {
                path.push(k.clone());
                leaves(v, path, out);
                path.pop();
            }
        }
        toml::Value::Array(items) if items.iter().all(|i| i.is_table()) && !items.is_empty() => {
            for (i, v) in items.iter().enumerate() {
                path.push(i.to_string());
                leaves(v, path, out);
                path.pop();
            }
        }
        _ => out.push(path.clone()),
    }
}

fn leaf_mut<'a>(value: &'a mut toml::Value, path: &[String]) -> Option<&'a mut toml::Value> {
    let mut v = value;
    for seg in path {
        v = match v {
            toml::Value::Table(t) => t.get_mut(seg)?,
            toml::Value::Array(items) => items.get_mut(seg.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    Some(v)
}

fn scaled(v: &toml::Value, factor: f64) -> Option<toml::Value> {
    match v {
        toml::Value::Float(x) => Some(toml::Value::Float(x * factor)),
        toml::Value::Integer(i) => Some(toml::Value::Float(*i as f64 * factor)),
        toml::Value::Array(items) => {
            items.iter().map(|i| scaled(i, factor)).collect::<Option<Vec<_>>>().map(toml::Value::Array)
        }
        _ => None,
    }
}

/// Replace leaves of a valid case: `(which leaf, what value)` pairs; the text stays valid TOML.
pub fn replace_values(text: &str, edits: &[(usize, Value)]) -> String {
    let Ok(table) = text.parse::<toml::Table>() else { return text.to_string() };
    let mut doc = toml::Value::Table(table);
    let mut all = Vec::new();
    leaves(&doc, &mut Vec::new(), &mut all);
    if all.is_empty() {
        return text.to_string();
    }
    for (which, value) in edits {
        let path = &all[which % all.len()];
        let Some(leaf) = leaf_mut(&mut doc, path) else { continue };
        let new = match value {
            Value::Literal(i) => {
                Some(format!("v = {}", VALUES[*i]).parse::<toml::Table>().expect("valid")["v"].clone())
            }
            Value::Scale(f) => scaled(leaf, *f),
        };
        if let Some(new) = new {
            *leaf = new;
        }
    }
    toml::to_string(&doc).unwrap_or_else(|_| text.to_string())
}
