//! The case-file contract: strict parsing, overrides and levels, and errors that name the
//! file, the key and the line (shared/CASE_FORMAT.md). Each bad input states the message it
//! must produce.

use otm_var::case::{LoadedCase, Override};
use std::path::PathBuf;

const BASE: &str = r#"[run]
name = "t"
end_time = 1e-5
output_interval = 1e-6

[[materials]]
name = "steel"
model = "hencky"
density = 7800.0
youngs_modulus = 200e9
poisson_ratio = 0.3

[[bodies]]
name = "block"
material = "steel"
geometry = { kind = "box", min = [0.0, 0.0, 0.0], max = [0.01, 0.01, 0.01] }
spacing = 1e-3

[levels.coarse]
"bodies.block.spacing" = 2e-3

[levels.fine]
bodies.block.spacing = 0.5e-3
"#;

fn load(text: &str, level: Option<&str>, overrides: &[&str]) -> Result<LoadedCase, otm_var::case::CaseError> {
    let overrides: Vec<Override> = overrides.iter().map(|o| Override::parse(o).unwrap()).collect();
    LoadedCase::from_text(text.to_string(), PathBuf::from("cases/t.toml"), PathBuf::from("cases"), level, &overrides)
}

#[test]
fn base_case_parses_with_defaults() {
    let c = load(BASE, None, &[]).unwrap().case;
    assert_eq!(c.solver.cfl, 0.3);
    assert_eq!(c.solver.gamma, 1.8);
    assert_eq!(c.bodies[0].spacing, 1e-3);
    assert!(c.run.stop_when_settled, "a ballistic run ends once settled unless told otherwise");
    assert!(!load(BASE, None, &["run.stop_when_settled=false"]).unwrap().case.run.stop_when_settled);
}

#[test]
fn levels_and_overrides_apply() {
    assert_eq!(load(BASE, Some("coarse"), &[]).unwrap().case.bodies[0].spacing, 2e-3);
    assert_eq!(load(BASE, Some("fine"), &[]).unwrap().case.bodies[0].spacing, 0.5e-3);
    let c = load(BASE, Some("coarse"), &["bodies.block.velocity=[0,0,-300]", "solver.cfl=0.2"]).unwrap().case;
    assert_eq!(c.bodies[0].velocity, [0.0, 0.0, -300.0]);
    assert_eq!(c.solver.cfl, 0.2);
    assert_eq!(c.bodies[0].spacing, 2e-3);
}

/// (mutation of BASE, substring the error must contain)
fn bad_inputs() -> Vec<(String, &'static str)> {
    vec![
        (
            BASE.replace("spacing = 1e-3", "spacing = 1e-3\nspcing = 2"),
            "t.toml:18: key `bodies[0].spcing`: unknown field `spcing`",
        ),
        (
            BASE.replace("density = 7800.0", "density = -7800.0"),
            "t.toml:9: key `materials[0].density`: must be positive",
        ),
        (
            BASE.replace("poisson_ratio = 0.3", "poisson_ratio = 0.5"),
            "t.toml:11: key `materials[0].poisson_ratio`: must lie in (-1, 0.5)",
        ),
        (
            BASE.replace("material = \"steel\"", "material = \"steal\""),
            "t.toml:15: key `bodies[0].material`: no material named `steal`",
        ),
        (BASE.replace("end_time = 1e-5", "end_time = 0.0"), "t.toml:3: key `run.end_time`: must be positive"),
        (BASE.replace("end_time = 1e-5", "end_time = \"soon\""), "t.toml:3: key `run.end_time`: invalid type: string"),
        (BASE.replace("kind = \"box\"", "kind = \"blob\""), "t.toml:16: key `bodies[0].geometry"),
        (
            BASE.replace("spacing = 1e-3", "spacing = 1e-9"),
            "key `bodies[0].spacing`: would create about 1.00e21 material points",
        ),
        (BASE.replace("[run]", "[run\n"), "t.toml:1: TOML syntax"),
        (
            format!("{BASE}\n[[boundary]]\nbody = \"block\"\nwhere = {{ z_min = 0.0 }}\nwall = true\nfix = [\"z\"]\n"),
            "key `boundary[0].wall`: a rigid wall takes no `fix`, `symmetry` or `velocity`",
        ),
        (
            format!("{BASE}\n[[boundary]]\nbody = \"block\"\nwhere = {{ z_min = 0.0 }}\nwall = true\n")
                .replace("output_interval = 1e-6", "output_interval = 1e-6\nmode = \"variational\""),
            "key `boundary[0].wall`: rigid walls are explicit-only",
        ),
        (
            format!("{BASE}\n[[indenters]]\nbody = \"block\"\ncenter = [0.0, 0.0, 0.02]\nradius = 0.01\n"),
            "key `indenters[0].body`: an indenter needs the variational mode",
        ),
        (
            format!("{BASE}\n[[indenters]]\nbody = \"plate\"\ncenter = [0.0, 0.0, 0.02]\nradius = 0.01\n"),
            "key `indenters[0].body`: no body named `plate`",
        ),
        (
            format!("{BASE}\n[[indenters]]\nbody = \"block\"\ncenter = [0.0, 0.0, 0.02]\nradius = -0.01\n")
                .replace("output_interval = 1e-6", "output_interval = 1e-6\nmode = \"variational\""),
            "key `indenters[0].radius`: must be positive",
        ),
        (
            BASE.replace("model = \"hencky\"", "model = \"j2-thermoviscoplastic\""),
            "t.toml:6: key `materials[0]`: model j2-thermoviscoplastic needs `yield_stress`",
        ),
        (
            BASE.replace("[[bodies]]\nname = \"block\"", "[[bodies]]\nname = \"block\"\n[[bodies]]\nname = \"block\""),
            "t.toml",
        ),
        // Non-finite or absurd physical input that `check` used to pass and `run` panicked on
        // (#22: velocity [0, 0, -inf] indexed out of bounds; -1e200 made a NaN clamp bound).
        (
            BASE.replace("spacing = 1e-3\n", "spacing = 1e-3\nvelocity = [0.0, 0.0, -inf]\n"),
            "key `bodies[0].velocity`: must be finite",
        ),
        (
            BASE.replace("spacing = 1e-3\n", "spacing = 1e-3\nvelocity = [0.0, 0.0, -1e200]\n"),
            "key `bodies[0].velocity`: must be finite, each component at most",
        ),
        (
            BASE.replace("spacing = 1e-3\n", "spacing = 1e-3\nangular_velocity = [nan, 0.0, 0.0]\n"),
            "key `bodies[0].angular_velocity`: must be finite",
        ),
        (
            BASE.replace("max = [0.01, 0.01, 0.01]", "max = [nan, 0.01, 0.01]"),
            "key `bodies[0].geometry`: every number must be finite, got NaN",
        ),
        // Intervals below the time resolution: a next output time that never moved on hung
        // the run at 100% CPU (#22).
        (
            BASE.replace("output_interval = 1e-6", "output_interval = 1e-30"),
            "t.toml:4: key `run.output_interval`: 1e-30 s is below the time resolution",
        ),
        (
            BASE.replace("[levels.coarse]", "[output]\ncheckpoint_interval = 1e-20\n\n[levels.coarse]"),
            "key `output.checkpoint_interval`: 1e-20 s is below the time resolution",
        ),
        // A mistake inside a level is found without --level, at its line (#22: it was found
        // only with --level, and then without a line).
        (BASE.replace("bodies.block.spacing = 0.5e-3", "bodies.block.spacingg = 0.5e-3"), "t.toml:23: key `levels.fine.bodies.block.spacingg`: with level `fine`, key `bodies[0].spacingg`: unknown field `spacingg`"),
        (BASE.replace("\"bodies.block.spacing\" = 2e-3", "\"bodies.block.spacing\" = -2e-3"), "t.toml:20: key `levels.coarse.bodies.block.spacing`: with level `coarse`, key `bodies[0].spacing`: must be positive"),
        (
            BASE.replace("output_interval = 1e-6", "output_interval = 1e-6\nmode_after_exit = \"explicit\""),
            "key `run.mode_after_exit`: only \"variational\" after an explicit run is supported",
        ),
        (
            BASE.replace("output_interval = 1e-6", "output_interval = 1e-6\nmode_after_exit = \"variational\"\ncfl_after_exit = 0.0"),
            "key `run.cfl_after_exit`: must be positive",
        ),
        (
            BASE.replace("[[materials]]", "[solver]\nmax_plastic_increment = -0.1\n\n[[materials]]"),
            "key `solver.max_plastic_increment`: must be positive",
        ),
        // Quasi-static steps need the variational mode with fixed steps.
        (
            BASE.replace("[[materials]]", "[solver]\ninertia = false\n\n[[materials]]"),
            "key `solver.inertia`: quasi-static steps (inertia = false) need run.mode = \"variational\"",
        ),
        // A box selects nodes to hold, not a plane to mirror or a wall.
        (
            BASE.replace(
                "[levels.coarse]",
                "[[boundary]]\nbody = \"block\"\nwhere = { box = { min = [0.0, 0.0, 0.0], max = [1e-3, 1e-3, 1e-3] } }\nsymmetry = true\n\n[levels.coarse]",
            ),
            "key `boundary[0].where`: a box selects nodes for `fix` only",
        ),
        (
            BASE.replace(
                "[levels.coarse]",
                "[[boundary]]\nbody = \"block\"\nwhere = { box = { min = [0.0, 0.0, 0.0], max = [1e-3, 1e-3, 1e-3] }, x_min = 0.0 }\nfix = [\"x\"]\n\n[levels.coarse]",
            ),
            "key `boundary[0].where`: needs exactly one selector (x_min, ..., z_max, plane or box), found 2",
        ),
        // The nodal remainder is what APIC's affine fields leave: no other transfer has one.
        (
            BASE.replace("[[materials]]", "[solver]\nkeep_nodal_remainder = true\n\n[[materials]]"),
            "key `solver.keep_nodal_remainder`: applies to velocity_transfer = \"apic\" only",
        ),
        // A name that would break the rows of bodies.csv (#22, CSV quoting).
        (
            BASE.replace("name = \"block\"", "name = \"le,ft\\nX\""),
            "key `bodies[0].name`: `le,ft\\nX` must be a plain name",
        ),
    ]
}

#[test]
fn bad_inputs_name_file_key_and_line() {
    for (text, expected) in bad_inputs() {
        let e = load(&text, None, &[]).expect_err(expected).to_string();
        assert!(e.contains(expected), "expected `{expected}` in `{e}`");
    }
}

#[test]
fn bad_overrides_and_levels_are_errors() {
    let e = load(BASE, None, &["bodies.shell.spacing=1e-3"]).unwrap_err().to_string();
    assert!(e.contains("no entry `shell` in `bodies`"), "{e}");
    let e = load(BASE, None, &["solver.nonsense=1"]).unwrap_err().to_string();
    assert!(e.contains("unknown field `nonsense`"), "{e}");
    let e = load(BASE, Some("huge"), &[]).unwrap_err().to_string();
    assert!(e.contains("no level `huge`") && e.contains("coarse, fine"), "{e}");
    assert!(Override::parse("novalue").is_err());
}

/// Radii beyond the bodies and boundaries that select no node are refused before a run (#22:
/// `contact.radius = 1e300` ran for ever, `fracture.epsilon = 1e6` exhausted 24 GiB through
/// the mirror images of a slab, and a boundary selecting no node passed `check`).
#[test]
fn what_cannot_run_is_refused_with_file_key_and_line() {
    use otm_var::kinematics::discretisation::Discretisation;
    use otm_var::physics::boundary::Constraints;
    let fracture = "[fracture]\nmodel = \"eigenerosion\"\nepsilon = 1e6\n\n[levels.coarse]";
    for (text, expected) in [
        (
            BASE.replace("[levels.coarse]", "[contact]\nradius = 1e300\n\n[levels.coarse]"),
            "t.toml:20: key `contact.radius`: 1e300 m is beyond the max-ent support",
        ),
        (
            BASE.replace("[levels.coarse]", "[contact]\nradius = 0.5\n\n[levels.coarse]"),
            "key `contact.radius`: 5e-1 m is beyond",
        ),
        (
            BASE.replace("[levels.coarse]", fracture),
            "t.toml:21: key `fracture.epsilon`: 1e6 m is beyond the size of the bodies",
        ),
    ] {
        let loaded = load(&text, None, &[]).unwrap();
        let e = Discretisation::from_case(&loaded).expect_err(expected).to_string();
        assert!(e.contains(expected), "expected `{expected}` in `{e}`");
    }
    let text = BASE.replace(
        "[levels.coarse]",
        "[[boundary]]\nbody = \"block\"\nwhere = { z_min = 0.5 }\nfix = [\"z\"]\n\n[levels.coarse]",
    );
    let loaded = load(&text, None, &[]).unwrap();
    let d = Discretisation::from_case(&loaded).unwrap();
    let e = Constraints::from_case(&loaded, &d).expect_err("no node").to_string();
    assert!(e.contains("t.toml:21: key `boundary[0].where`: selects no node of body `block`"), "{e}");
}
