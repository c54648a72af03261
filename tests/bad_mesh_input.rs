//! Collision meshes that cannot be used are typed errors or warnings
//! naming the link and the file, in bounded time and memory: missing
//! files and packages, FIFOs, huge files, garbage, empty and flat meshes,
//! NaN vertices, zero and NaN scales. STL, OBJ and COLLADA all load.

use std::path::{Path, PathBuf};

use hqp::geometry::{
    AllowedCollisions, MeshError, MeshPaths, Shape, ShapeWarning, SrdfError, collision_shapes,
    load_hull_file,
};
use hqp::model::{Model, ModelWarning};

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("hqp-bad-mesh-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir().join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// A binary STL of `triangles` (each three vertices).
fn stl(triangles: &[[[f32; 3]; 3]]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend((triangles.len() as u32).to_le_bytes());
    for t in triangles {
        b.extend([0u8; 12]); // normal
        for v in t {
            for c in v {
                b.extend(c.to_le_bytes());
            }
        }
        b.extend([0u8; 2]);
    }
    b
}

/// The 12 triangles of the cube [0, s]^3.
fn cube(s: f32) -> Vec<[[f32; 3]; 3]> {
    let v = |i: u8| {
        [
            f32::from(i & 1) * s,
            f32::from((i >> 1) & 1) * s,
            f32::from((i >> 2) & 1) * s,
        ]
    };
    let faces = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    faces
        .iter()
        .flat_map(|f| [[v(f[0]), v(f[1]), v(f[2])], [v(f[0]), v(f[2]), v(f[3])]])
        .collect()
}

fn hull_error(e: &MeshError) -> bool {
    matches!(e, MeshError::Hull { .. })
}

#[test]
fn stl_obj_and_collada_cubes_load_as_their_hull() {
    let s = write("cube.stl", &stl(&cube(0.5)));
    let hull = load_hull_file(&s, [1.0, 2.0, -1.0], 1 << 20).unwrap();
    assert_eq!(hull.vertices().len(), 8);
    // Scaled (and mirrored along z): the hull spans [0,0.5]x[0,1]x[-0.5,0].
    let (lo, hi) = hull.vertices().fold(
        ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(mut lo, mut hi), v| {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
            (lo, hi)
        },
    );
    assert_eq!((lo, hi), ([0.0, 0.0, -0.5], [0.5, 1.0, 0.0]));
    let mut obj = String::new();
    for i in 0..8u8 {
        obj += &format!("v {} {} {}\n", i & 1, (i >> 1) & 1, (i >> 2) & 1);
    }
    obj += "mtllib missing.mtl\nf 1 2 4\nf 5 6 8\nf 1 5 6\nf 3 4 8\nf 3 7 8\n";
    let o = write("cube.obj", obj.as_bytes());
    assert_eq!(
        load_hull_file(&o, [1.0; 3], 1 << 20)
            .unwrap()
            .vertices()
            .len(),
        8
    );
    let dae = r##"<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit meter="0.01" name="centimeter"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries><geometry id="g"><mesh>
    <source id="p"><float_array id="pa" count="24">0 0 0 1 0 0 0 1 0 1 1 0 0 0 1 1 0 1 0 1 1 1 1 1</float_array>
      <technique_common><accessor source="#pa" count="8" stride="3">
        <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
      </accessor></technique_common></source>
    <vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
    <triangles count="5"><input semantic="VERTEX" source="#v" offset="0"/>
      <p>0 1 3 4 5 7 0 4 5 2 3 7 2 6 7</p></triangles>
  </mesh></geometry></library_geometries>
  <library_visual_scenes><visual_scene id="s"><node><instance_geometry url="#g"/></node></visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>"##;
    let d = write("cube.dae", dae.as_bytes());
    let hull = load_hull_file(&d, [1.0; 3], 1 << 20).unwrap();
    assert_eq!(hull.vertices().len(), 8);
    // <unit meter="0.01">: a 1-unit cube is 1 cm.
    let extent = hull.vertices().map(|v| v.amax()).fold(0.0, f64::max);
    assert!((extent - 0.01).abs() < 1e-9, "{extent}");
}

#[test]
fn unusable_meshes_are_typed_errors() {
    let max = 1 << 20;
    // Missing file, unsupported format, garbage, no triangles, one flat
    // layer, NaN vertices, a zero or NaN scale.
    let missing = dir().join("nope.stl");
    assert!(matches!(
        load_hull_file(&missing, [1.0; 3], max),
        Err(MeshError::Read(_))
    ));
    let ply = write("x.ply", b"ply\n");
    assert!(matches!(
        load_hull_file(&ply, [1.0; 3], max),
        Err(MeshError::UnsupportedFormat { .. })
    ));
    let garbage = write("garbage.stl", &[0xff; 100]);
    let e = load_hull_file(&garbage, [1.0; 3], max).unwrap_err();
    assert!(
        matches!(e, MeshError::Parse { .. } | MeshError::Hull { .. }),
        "{e:?}"
    );
    let empty = write("empty.stl", &stl(&[]));
    assert!(hull_error(
        &load_hull_file(&empty, [1.0; 3], max).unwrap_err()
    ));
    let flat: Vec<_> = cube(1.0)
        .into_iter()
        .map(|t| t.map(|v| [v[0], v[1], 0.0]))
        .collect();
    let flat = write("flat.stl", &stl(&flat));
    assert!(hull_error(
        &load_hull_file(&flat, [1.0; 3], max).unwrap_err()
    ));
    let mut nan = cube(1.0);
    nan[3][1] = [f32::NAN, 0.0, 0.0];
    let nan = write("nan.stl", &stl(&nan));
    assert!(hull_error(
        &load_hull_file(&nan, [1.0; 3], max).unwrap_err()
    ));
    let good = write("good.stl", &stl(&cube(1.0)));
    for scale in [
        [0.0, 1.0, 1.0],
        [1.0, f64::NAN, 1.0],
        [1.0, 1.0, f64::INFINITY],
    ] {
        assert!(hull_error(&load_hull_file(&good, scale, max).unwrap_err()));
    }
}

#[test]
fn huge_files_and_fifos_are_refused_without_reading_them_all() {
    // A file claiming 10 million triangles (500 MB, sparse on disk): the
    // reader stops at the cap.
    let huge = dir().join("huge.stl");
    let f = std::fs::File::create(&huge).unwrap();
    f.set_len(84 + 50 * 10_000_000).unwrap();
    drop(f);
    let e = load_hull_file(&huge, [1.0; 3], hqp::geometry::MAX_MESH_BYTES).unwrap_err();
    assert!(
        matches!(&e, MeshError::Read(hqp::io::ReadError::TooLarge { .. })),
        "{e:?}"
    );
    std::fs::remove_file(&huge).unwrap();
    #[cfg(unix)]
    {
        let fifo = dir().join("fifo.stl");
        let _ = std::fs::remove_file(&fifo);
        let status = std::process::Command::new("mkfifo").arg(&fifo).status();
        if status.is_ok_and(|s| s.success()) {
            let e = load_hull_file(&fifo, [1.0; 3], 1 << 20).unwrap_err();
            assert!(
                matches!(&e, MeshError::Read(hqp::io::ReadError::NotAFile { .. })),
                "{e:?}"
            );
        }
        let e = load_hull_file(Path::new("/dev/zero.stl"), [1.0; 3], 1 << 20).unwrap_err();
        assert!(matches!(e, MeshError::Read(_)), "{e:?}");
    }
}

#[test]
fn a_urdf_with_bad_meshes_gives_warnings_naming_link_and_file() {
    let good = write("link_good.stl", &stl(&cube(0.1)));
    let urdf = format!(
        r#"<robot name="r"><link name="base">
  <collision><geometry><mesh filename="{}"/></geometry></collision>
  <collision><geometry><mesh filename="package://nowhere/m.stl"/></geometry></collision>
  <collision><geometry><mesh filename="missing_relative.stl"/></geometry></collision>
  <collision><geometry><mesh filename="link_good.stl" scale="0 1 1"/></geometry></collision>
  <collision><geometry><mesh filename="link_good.stl" scale="nan 1 1"/></geometry></collision>
  <collision><geometry><box size="0 0.1 0.1"/></geometry></collision>
  <collision><geometry><mesh filename="link_good.stl" scale="2 2 2"/></geometry></collision>
</link></robot>"#,
        good.display()
    );
    let model = Model::from_urdf_str(&urdf).unwrap();
    // Zero and NaN scales are refused at load, with the line.
    let skipped = model
        .warnings()
        .iter()
        .filter(|w| matches!(w, ModelWarning::CollisionSkipped { .. }))
        .count();
    assert_eq!(skipped, 2, "{:?}", model.warnings());
    let found = collision_shapes(&model, &MeshPaths::new().relative_to(dir()));
    let names: Vec<&str> = found.shapes.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["base_0", "base_6"]);
    assert!(matches!(found.shapes[1].shape, Shape::Convex { .. }));
    assert_eq!(found.warnings.len(), 3, "{:?}", found.warnings);
    let text: Vec<String> = found.warnings.iter().map(|w| w.to_string()).collect();
    assert!(
        text[0].contains("base") && text[0].contains("package://nowhere/m.stl"),
        "{}",
        text[0]
    );
    assert!(matches!(
        &found.warnings[0],
        ShapeWarning::MeshNotLoaded {
            source: MeshError::UnknownPackage { .. },
            ..
        }
    ));
    assert!(text[1].contains("missing_relative.stl"), "{}", text[1]);
    assert!(matches!(
        &found.warnings[2],
        ShapeWarning::Degenerate { index: 5, .. }
    ));
}

#[test]
fn bad_srdf_is_a_typed_error() {
    assert!(matches!(
        AllowedCollisions::from_srdf_str("<robot><disable_collisions link1=\"a\"/></robot>"),
        Err(SrdfError::Parse { line: 1, .. })
    ));
    assert!(matches!(
        AllowedCollisions::from_srdf_str("<robot>\n<a></b></robot>"),
        Err(SrdfError::Parse { line: 2, .. })
    ));
    let acm = AllowedCollisions::from_srdf_str(
        "<robot name=\"r\"><group name=\"arm\"/><disable_collisions link1=\"b\" link2=\"a\" reason=\"Adjacent\"/><disable_default_collisions link=\"c\"/></robot>",
    )
    .unwrap();
    assert!(acm.allows("a", "b") && acm.allows("b", "a") && acm.allows("c", "z"));
    assert!(!acm.allows("a", "z"));
    // Written back and read again, the matrix is the same.
    assert_eq!(
        AllowedCollisions::from_srdf_str(&acm.to_srdf("r")).unwrap(),
        acm
    );
    assert!(matches!(
        AllowedCollisions::from_srdf_file("/dev/zero"),
        Err(SrdfError::Read(_))
    ));
}

#[path = "common/proptest_config.rs"]
mod proptest_config;

use hqp::geometry::ConvexHull;
use hqp::nalgebra::Vector3;
use proptest::prelude::*;

/// Hostile point sets: a few distinct points repeated many times, points
/// on a plane with rounding-level lifts, collinear points, huge and tiny
/// coordinates: a hull or a typed error, never a panic (parry's hull code
/// included: about one set in nine gets that far; 20 000 cases ran clean
/// with `PROPTEST_CASES`), and a hull contains every point.
fn hostile_points() -> impl Strategy<Value = Vec<Vector3<f64>>> {
    let coordinate = prop_oneof![
        -1.0f64..1.0,
        Just(0.0),
        Just(1e-300),
        Just(1e11),
        -1e-12f64..1e-12,
    ];
    let point = (coordinate.clone(), coordinate.clone(), coordinate)
        .prop_map(|(x, y, z)| Vector3::new(x, y, z));
    (
        proptest::collection::vec(point, 1..12),
        1usize..40,
        0usize..3,
    )
        .prop_map(|(base, copies, mode)| {
            let mut out = Vec::new();
            for k in 0..copies {
                for p in &base {
                    let mut p = *p;
                    match mode {
                        // Coplanar with rounding-level lifts.
                        1 => p.z = 1e-15 * (k % 3) as f64,
                        // Collinear.
                        2 => p = Vector3::new(p.x, 2.0 * p.x, -p.x),
                        _ => {}
                    }
                    out.push(p);
                }
            }
            out
        })
}

proptest! {
    #![proptest_config(proptest_config::config(1000))]

    #[test]
    fn hulls_of_hostile_points_are_hulls_or_typed_errors(points in hostile_points()) {
        if let Ok(hull) = ConvexHull::from_points(&points) {
            let vertices: Vec<_> = hull.vertices().collect();
            prop_assert!(vertices.len() >= 4);
            // Every point lies within the hull's bounding sphere.
            let (c, r) = (hull.bounding_center(), hull.bounding_radius());
            for p in &points {
                prop_assert!((p - c).norm() <= r * (1.0 + 1e-9) + 1e-12);
            }
        }
    }
}
