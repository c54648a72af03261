//! Bad and large URDF input, tried on purpose: deep nesting (refused without
//! recursing, on a small stack), duplicate names, non-finite and overflowing
//! numbers, ill-formed trees, truncated and mismatched XML, junk, long chains
//! (loaded, their load times printed, never asserted) and random mutations of
//! a valid file. Every case returns a typed `ModelError` or a model; none
//! panics.

mod common;

use std::sync::Arc;
use std::time::Instant;

use faer::Mat;
use hqp::model::{JacobianFrame, KinematicState, Model, ModelError};
use proptest::prelude::*;

fn err(xml: &str) -> ModelError {
    Model::from_urdf_str(xml).expect_err("must be rejected")
}

fn robot(version: &str, body: &str) -> String {
    format!("<robot name=\"r\"{version}>\n<link name=\"base\"/>\n{body}\n</robot>\n")
}

fn revolute(name: &str, parent: &str, child: &str) -> String {
    format!(
        "<joint name=\"{name}\" type=\"revolute\"><parent link=\"{parent}\"/><child link=\"{child}\"/>\
         <origin xyz=\"0 0 0.01\"/><axis xyz=\"0 0 1\"/>\
         <limit lower=\"-1\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>\n"
    )
}

fn fixed(name: &str, parent: &str, child: &str, origin: &str) -> String {
    format!(
        "<joint name=\"{name}\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"{child}\"/>{origin}</joint>\n"
    )
}

fn line_of(xml: &str, needle: &str, nth: usize) -> usize {
    let (offset, _) = xml.match_indices(needle).nth(nth).expect("needle");
    xml[..offset].matches('\n').count() + 1
}

/// `<x>` nested `levels` deep.
fn nested(levels: usize) -> String {
    let mut s = String::with_capacity(levels * 7);
    for _ in 0..levels {
        s.push_str("<x>");
    }
    for _ in 0..levels {
        s.push_str("</x>");
    }
    s
}

// -------------------------------------------------------------- nesting

#[test]
fn deep_nesting_is_refused_on_a_small_stack() {
    let handle = std::thread::Builder::new()
        .stack_size(256 * 1024)
        .spawn(|| {
            let xml = format!(
                "<robot name=\"r\">\n<link name=\"base\">{}</link>\n</robot>",
                nested(20_000)
            );
            assert!(xml.len() > 130_000, "{}", xml.len());
            Model::from_urdf_str(&xml).map(|_| ())
        })
        .unwrap();
    let e = handle.join().expect("no stack overflow").unwrap_err();
    assert!(
        matches!(e, ModelError::TooDeep { line: 2, max: 256 }),
        "{e:?}"
    );
    assert!(e.to_string().contains("deeper than 256"), "{e}");
}

#[test]
fn three_hundred_levels_are_too_deep() {
    let xml = robot("", &format!("<link name=\"a\">{}</link>", nested(300)));
    assert!(matches!(err(&xml), ModelError::TooDeep { max: 256, .. }));
}

#[test]
fn two_hundred_levels_in_a_gazebo_block_load() {
    let xml = robot("", &format!("<gazebo>{}</gazebo>", nested(200)));
    let model = Model::from_urdf_str(&xml).unwrap();
    assert_eq!(model.nv(), 0);
}

// ---------------------------------------------------------- duplicates

#[test]
fn duplicate_names_give_both_lines() {
    let xml = robot(
        "",
        &[
            "<link name=\"a\"/>\n<link name=\"b\"/>\n",
            &revolute("j1", "base", "a"),
            &revolute("j1", "a", "b"),
        ]
        .concat(),
    );
    let e = err(&xml);
    match &e {
        ModelError::DuplicateName {
            kind,
            name,
            line,
            first_line,
        } => {
            assert_eq!((*kind, name.as_str()), ("joint", "j1"));
            assert_eq!(*first_line, Some(line_of(&xml, "<joint", 0)));
            assert_eq!(*line, Some(line_of(&xml, "<joint", 1)));
        }
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("duplicate joint name `j1`"), "{e}");

    let xml = robot("", "<link name=\"a\"/>\n\n<link name=\"a\"/>\n");
    let e = err(&xml);
    assert!(
        matches!(&e, ModelError::DuplicateName { kind: "link", name, line: Some(5), first_line: Some(3) } if name == "a"),
        "{e:?}"
    );
}

// ------------------------------------------------------------- numbers

#[test]
fn nan_and_zero_quaternions_are_invalid() {
    for quat in ["nan 0 0 1", "0 0 0 0", "0 0 0 1e-300"] {
        let xml = robot(
            " version=\"1.1\"",
            &format!(
                "<link name=\"a\"/>{}",
                fixed(
                    "j1",
                    "base",
                    "a",
                    &format!("<origin quat_xyzw=\"{quat}\"/>")
                )
            ),
        );
        let e = err(&xml);
        assert!(
            matches!(&e, ModelError::InvalidElement { element, line: Some(_), .. } if element == "<origin> of joint `j1`"),
            "{quat}: {e:?}"
        );
        assert!(e.to_string().contains("quat_xyzw"), "{e}");
    }
}

#[test]
fn origins_that_overflow_are_non_finite() {
    let origin = "<origin xyz=\"1e308 0 0\"/>";
    let xml = robot(
        "",
        &[
            "<link name=\"a\"/><link name=\"b\"/>\n",
            &fixed("j1", "base", "a", origin),
            &fixed("j2", "a", "b", origin),
        ]
        .concat(),
    );
    let e = err(&xml);
    assert!(
        matches!(&e, ModelError::NonFinite { context } if context.contains("`b`")),
        "{e:?}"
    );
    assert!(e.to_string().contains("frame `b`"), "{e}");
}

#[test]
fn inf_nan_and_overflowing_literals_are_invalid() {
    for bad in ["inf", "-inf", "nan", "NaN", "1e400", "infinity"] {
        let limit = format!(
            "<joint name=\"j1\" type=\"revolute\"><parent link=\"base\"/><child link=\"a\"/>\
             <limit lower=\"{bad}\" upper=\"1\" effort=\"1\" velocity=\"1\"/></joint>"
        );
        let e = err(&robot("", &format!("<link name=\"a\"/>{limit}")));
        assert!(
            matches!(&e, ModelError::InvalidElement { element, .. } if element == "<limit> of joint `j1`"),
            "{bad}: {e:?}"
        );
        assert!(e.to_string().contains("`lower`"), "{e}");

        let velocity = limit
            .replace(&format!("lower=\"{bad}\""), "lower=\"-1\"")
            .replace("velocity=\"1\"", &format!("velocity=\"{bad}\""));
        let e = err(&robot("", &format!("<link name=\"a\"/>{velocity}")));
        assert!(
            matches!(e, ModelError::InvalidElement { .. }),
            "{bad}: {e:?}"
        );

        for attr in ["xyz", "rpy"] {
            let origin = format!("<origin {attr}=\"0 {bad} 0\"/>");
            let xml = robot(
                "",
                &format!("<link name=\"a\"/>{}", fixed("j1", "base", "a", &origin)),
            );
            let e = err(&xml);
            assert!(
                matches!(&e, ModelError::InvalidElement { element, .. } if element == "<origin> of joint `j1`"),
                "{attr}={bad}: {e:?}"
            );
            assert!(e.to_string().contains(&format!("`{attr}`")), "{e}");
        }
    }
}

// ---------------------------------------------------------------- trees

#[test]
fn ill_formed_trees_are_not_trees() {
    let two_parents = robot(
        "",
        &[
            "<link name=\"a\"/><link name=\"b\"/>\n",
            &fixed("ja", "base", "a", ""),
            &fixed("jb1", "base", "b", ""),
            &fixed("jb2", "a", "b", ""),
        ]
        .concat(),
    );
    let cycle = robot(
        "",
        &[
            "<link name=\"a\"/><link name=\"b\"/>\n",
            &fixed("jab", "a", "b", ""),
            &fixed("jba", "b", "a", ""),
        ]
        .concat(),
    );
    let two_roots = robot(
        "",
        &[
            "<link name=\"a\"/><link name=\"other\"/>\n",
            &fixed("ja", "base", "a", ""),
        ]
        .concat(),
    );
    let self_loop = robot("", &fixed("j", "base", "base", ""));
    for (xml, words) in [
        (
            two_parents,
            &["`b`", "child of two joints", "jb1", "jb2"][..],
        ),
        (cycle, &["cycle", "not reachable", "`base`"][..]),
        (two_roots, &["several root links", "base", "other"][..]),
        (self_loop, &["`j`", "itself"][..]),
    ] {
        let e = err(&xml);
        let ModelError::NotATree { reason } = &e else {
            panic!("{e:?}\n{xml}");
        };
        for w in words {
            assert!(reason.contains(w), "`{w}` not in `{reason}`");
        }
        assert!(e.to_string().starts_with("the URDF is not a tree: "), "{e}");
    }
}

#[test]
fn revolute_without_limit_in_version_1_2_is_missing_limits() {
    let xml = robot(
        " version=\"1.2\"",
        "<link name=\"a\"/><joint name=\"j1\" type=\"revolute\"><parent link=\"base\"/>\
         <child link=\"a\"/><axis xyz=\"0 0 1\"/></joint>",
    );
    let e = err(&xml);
    assert!(
        matches!(&e, ModelError::MissingLimits { joint } if joint == "j1"),
        "{e:?}"
    );
}

// ------------------------------------------------------------------ XML

#[test]
fn truncated_and_mismatched_xml_are_parse_errors_with_a_line() {
    let full = robot(
        "",
        &format!("<link name=\"a\"/>\n{}", revolute("j1", "base", "a")),
    );
    let cut = full.find("<limit").unwrap() + 9;
    for (xml, what) in [
        (full[..cut].to_owned(), "cut inside a tag"),
        (full[..full.len() - 10].to_owned(), "cut before </robot>"),
        (
            "<robot name=\"r\">\n<link name=\"a\">\n</joint>\n</robot>".to_owned(),
            "mismatched",
        ),
        (
            "<robot name=\"r\">\n<link name=\"a\"/>\n</robot>\n</robot>".to_owned(),
            "extra end tag",
        ),
    ] {
        let e = err(&xml);
        let ModelError::Parse { line, message } = &e else {
            panic!("{what}: {e:?}");
        };
        let line = line.unwrap_or_else(|| panic!("{what}: no line"));
        assert!(
            line >= 1 && line <= xml.lines().count() + 1,
            "{what}: {line}"
        );
        assert!(!message.is_empty());
        assert!(e.to_string().contains(&format!("at line {line}")), "{e}");
    }
}

#[test]
fn junk_and_empty_text_are_typed_errors() {
    let junk: String = "lorem ipsum dolor sit amet 12345 "
        .chars()
        .cycle()
        .take(1 << 20)
        .collect();
    assert!(matches!(
        err(&junk),
        ModelError::NoRobotElement { found } if found.is_empty()
    ));
    assert!(matches!(
        err(""),
        ModelError::NoRobotElement { found } if found.is_empty()
    ));
    assert!(matches!(err("   \n\t "), ModelError::NoRobotElement { .. }));
    let brackets: String = "<<>></ =\"".chars().cycle().take(1 << 20).collect();
    let e = err(&brackets);
    assert!(
        matches!(
            e,
            ModelError::Parse { .. } | ModelError::NoRobotElement { .. }
        ),
        "{e:?}"
    );
}

// --------------------------------------------------------- long chains

fn chain(links: usize) -> String {
    let mut body = String::with_capacity(links * 260);
    for i in 1..=links {
        body.push_str(&format!("<link name=\"l{i}\"/>\n"));
    }
    for i in 1..=links {
        let parent = if i == 1 {
            "base".to_owned()
        } else {
            format!("l{}", i - 1)
        };
        body.push_str(&revolute(&format!("j{i}"), &parent, &format!("l{i}")));
    }
    robot("", &body)
}

#[test]
fn long_chains_load() {
    for links in [500, 1000, 5000] {
        let xml = chain(links);
        let start = Instant::now();
        let model = Model::from_urdf_str(&xml).unwrap();
        let elapsed = start.elapsed();
        eprintln!(
            "{links}-link chain ({} KB): loaded in {elapsed:?}",
            xml.len() / 1024
        );
        assert_eq!(model.nv(), links);
        assert_eq!(
            model.frame_name(model.tip().unwrap()).unwrap(),
            format!("l{links}")
        );
        if links == 5000 {
            let model = Arc::new(model);
            let mut state = KinematicState::new(model.clone());
            let q: Vec<f64> = (0..links).map(|i| 0.001 * (i % 7) as f64).collect();
            state.update(&q).unwrap();
            let mut jac = Mat::zeros(6, links);
            state
                .frame_jacobian_into(
                    model.tip().unwrap(),
                    JacobianFrame::WorldAligned,
                    jac.as_mut(),
                )
                .unwrap();
            assert_eq!((jac.nrows(), jac.ncols()), (6, 5000));
            for c in 0..links {
                for r in 0..6 {
                    assert!(jac[(r, c)].is_finite(), "({r}, {c})");
                }
            }
            // Every joint turns about z: the angular rows are (0, 0, 1).
            assert!((0..links).all(|c| (jac[(5, c)] - 1.0).abs() < 1e-9));
        }
    }
}

// ------------------------------------------------------------ mutations

const SMALL: &str = r#"<?xml version="1.0"?>
<robot name="r" version="1.1">
  <link name="base"><visual><geometry><box size="1 1 1"/></geometry></visual></link>
  <link name="a"><collision><origin xyz="0 0 0.05" rpy="0.1 0 0"/>
    <geometry><cylinder radius="0.02" length="0.1"/></geometry></collision></link>
  <link name="b"><collision><geometry><sphere radius="0.03"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.5"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="a"/><child link="b"/>
    <origin xyz="0.1 0 0" quat_xyzw="0 0 0 1"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.2" effort="1" velocity="1"/>
    <mimic joint="j1" multiplier="0.1"/></joint>
  <gazebo><sensor:camera name="x"/></gazebo>
</robot>
"#;

const ALPHABET: &[u8] = b"<>/\"= abcdefghijklmnopqrstuvwxyz0123456789";

#[derive(Debug, Clone)]
enum Mutation {
    Delete(usize, usize),
    Duplicate(usize, usize),
    Insert(usize, Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 1usize..40).prop_map(|(at, len)| Mutation::Delete(at, len)),
        (any::<usize>(), 1usize..80).prop_map(|(at, len)| Mutation::Duplicate(at, len)),
        (
            any::<usize>(),
            prop::collection::vec(prop::sample::select(ALPHABET), 1..12)
        )
            .prop_map(|(at, bytes)| Mutation::Insert(at, bytes)),
    ]
}

fn apply(text: &mut Vec<u8>, m: &Mutation) {
    let n = text.len();
    match m {
        Mutation::Delete(at, len) if n > 0 => {
            let at = at % n;
            text.drain(at..(at + len).min(n));
        }
        Mutation::Duplicate(at, len) if n > 0 => {
            let at = at % n;
            let piece = text[at..(at + len).min(n)].to_vec();
            text.splice(at..at, piece);
        }
        Mutation::Insert(at, bytes) => {
            let at = at % (n + 1);
            text.splice(at..at, bytes.iter().copied());
        }
        _ => {}
    }
}

#[test]
fn the_unmutated_file_loads() {
    let model = Model::from_urdf_str(SMALL).unwrap();
    assert_eq!(model.nv(), 1, "j2 follows j1");
    assert_eq!(model.collisions().count(), 2);
}

/// What a loaded model's collisions must be, whatever the text: finite
/// origins and finite, non-negative sizes, and a usable distance shape.
fn collisions_are_sane(model: &Model) -> Result<(), TestCaseError> {
    use hqp::model::CollisionGeometry as G;
    for c in model.collisions() {
        let o = c.origin.to_homogeneous();
        prop_assert!(o.iter().all(|v| v.is_finite()), "{c:?}");
        let sizes: Vec<f64> = match c.geometry {
            G::Sphere { radius } => vec![radius],
            G::Cylinder { radius, length } | G::Capsule { radius, length } => vec![radius, length],
            G::Box { size } => size.to_vec(),
            _ => vec![],
        };
        prop_assert!(sizes.iter().all(|v| v.is_finite() && *v >= 0.0), "{c:?}");
        if let Some(shape) = hqp::geometry::Shape::from_collision(&c) {
            let other = hqp::geometry::Shape::point(hqp::tasks::FramePoint::origin(model.base()));
            prop_assert!(hqp::geometry::ShapePair::new(shape, other).is_ok(), "{c:?}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(common::config(64))]

    #[test]
    fn mutated_urdf_never_panics(mutations in prop::collection::vec(mutation(), 1..5)) {
        let mut bytes = SMALL.as_bytes().to_vec();
        for m in &mutations {
            apply(&mut bytes, m);
        }
        // ASCII in, ASCII inserted: still UTF-8.
        let text = String::from_utf8(bytes).unwrap();
        if let Ok(model) = Model::from_urdf_str(&text) {
            let mut state = KinematicState::new(Arc::new(model.clone()));
            prop_assert!(state.update(&model.neutral()).is_ok());
            collisions_are_sane(&model)?;
        }
    }

    /// Hostile numbers in a collision (huge, tiny, negative, non-finite,
    /// junk, missing) never refuse the file: the collision is kept with
    /// sane sizes or skipped with a warning.
    #[test]
    fn hostile_collision_numbers_load_or_warn(
        radius in prop::sample::select(vec!["0.01", "1e308", "1e-320", "-0.5", "nan", "inf", "1e999", "abc", ""]),
        length in prop::sample::select(vec!["0.1", "0", "-1", "NaN", "-inf", "1 2"]),
        kind in prop::sample::select(vec!["sphere", "cylinder", "capsule", "box", "cone"]),
    ) {
        let shape = if kind == "box" {
            format!(r#"<box size="{radius} {length} 1"/>"#)
        } else {
            format!(r#"<{kind} radius="{radius}" length="{length}"/>"#)
        };
        let text = SMALL.replace(r#"<sphere radius="0.03"/>"#, &shape);
        let model = Model::from_urdf_str(&text).unwrap();
        prop_assert_eq!(model.nv(), 1);
        collisions_are_sane(&model)?;
        let skipped = model
            .warnings()
            .iter()
            .filter(|w| matches!(w, hqp::model::ModelWarning::CollisionSkipped { .. }))
            .count();
        prop_assert_eq!(model.collisions().count() + skipped, 2);
    }
}
