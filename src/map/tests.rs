use super::*;

fn meta(axes: Vec<Vec<f64>>, modes: usize) -> Meta {
    Meta::for_test(axes, modes)
}

fn mode(f: f64, z: f64) -> Option<Mode> {
    Some(Mode {
        freq_hz: f,
        damping: Some(z),
        amplitude: 1.5,
        snr_db: 40.0,
    })
}

/// A map whose mode 1 is f = 2 + 0.01·a + 0.02·b − 0.0001·a·b (bilinear) and mode 2 = 2 × that.
fn bilinear_map(missing: &[usize]) -> FrequencyMap {
    let axes = vec![vec![0.0, 30.0, 60.0, 90.0], vec![0.0, 45.0, 90.0]];
    let nodes = grid_points(&axes)
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let f = 2.0 + 0.01 * p[0] + 0.02 * p[1] - 0.0001 * p[0] * p[1];
            if missing.contains(&i) {
                vec![None, mode(2.0 * f, 0.03)]
            } else {
                vec![mode(f, 0.02), mode(2.0 * f, 0.03)]
            }
        })
        .collect();
    FrequencyMap::new(meta(axes, 2), nodes).unwrap()
}

fn truth(a: f64, b: f64) -> f64 {
    2.0 + 0.01 * a + 0.02 * b - 0.0001 * a * b
}

#[test]
fn both_readings_are_exact_for_bilinear_fields_and_return_the_nodes() {
    for how in [Interpolation::Cubic, Interpolation::Linear] {
        let mut map = bilinear_map(&[]);
        map.meta.interpolation = how;
        bilinear_is_exact(&map);
    }
}

fn bilinear_is_exact(map: &FrequencyMap) {
    for (i, p) in grid_points(&map.meta.axes_deg).iter().enumerate() {
        let e = map.at(p, Some(0.0)).unwrap();
        assert_eq!(e[0].unwrap().freq_hz, map.node(i)[0].unwrap().freq_hz);
        assert_eq!(e[0].unwrap().damping, Some(0.02));
        assert!(!e[0].unwrap().extrapolated);
    }
    for &(a, b) in &[(12.0, 80.0), (44.4, 3.3), (89.0, 46.0)] {
        let e = map.at(&[a, b], None).unwrap();
        assert!((e[0].unwrap().freq_hz - truth(a, b)).abs() < 1e-12);
        assert!((e[1].unwrap().freq_hz - 2.0 * truth(a, b)).abs() < 1e-12);
    }
    // Linear extrapolation beyond the edges, within the margin.
    let e = map.at(&[95.0, -5.0], Some(10.0)).unwrap()[0].unwrap();
    assert!(e.extrapolated);
    assert!((e.freq_hz - truth(95.0, -5.0)).abs() < 1e-12);
}

#[test]
fn cubic_follows_a_cubic_field_that_linear_cuts_across() {
    // Along one axis a cubic through 4 nodes, as an elbow mode curves over a 4-node axis.
    let cubic = |a: f64| 5.0 + 0.02 * a - 4e-4 * a * a + 2e-6 * a * a * a;
    let axes = vec![vec![0.0, 30.0, 60.0, 90.0]];
    let nodes: Vec<_> = axes[0]
        .iter()
        .map(|&a| vec![mode(cubic(a), 0.02)])
        .collect();
    let mut linear_meta = meta(axes.clone(), 1);
    linear_meta.interpolation = Interpolation::Linear;
    let smooth = FrequencyMap::new(meta(axes.clone(), 1), nodes.clone()).unwrap();
    let straight = FrequencyMap::new(linear_meta, nodes).unwrap();
    let f = |map: &FrequencyMap, a: f64| map.at(&[a], None).unwrap()[0].unwrap().freq_hz;
    for a in [7.0, 15.0, 44.0, 81.5] {
        assert!((f(&smooth, a) - cubic(a)).abs() < 1e-9, "cubic at {a}");
    }
    assert!((f(&straight, 15.0) - cubic(15.0)).abs() > 0.05);
    // On three nodes the cubic reading is the parabola through them.
    let parabola = |a: f64| 1.0 + 0.03 * a - 2e-4 * a * a;
    let axes = vec![vec![0.0, 20.0, 90.0]];
    let nodes = axes[0]
        .iter()
        .map(|&a| vec![mode(parabola(a), 0.02)])
        .collect();
    let map = FrequencyMap::new(meta(axes, 1), nodes).unwrap();
    assert!((f(&map, 50.0) - parabola(50.0)).abs() < 1e-9);
    // Beyond the edge: the tangent at the last node.
    let tangent = parabola(90.0) + (0.03 - 4e-4 * 90.0) * 5.0;
    assert!((f(&map, 95.0) - tangent).abs() < 1e-9);
}

#[test]
fn the_interpolation_is_named_in_the_file() {
    let mut map = bilinear_map(&[]);
    assert!(map.to_toml().contains("interpolation = \"cubic\""));
    map.meta.interpolation = Interpolation::Linear;
    let back = FrequencyMap::parse(&map.to_toml(), "m.toml").unwrap();
    assert_eq!(back.meta.interpolation, Interpolation::Linear);
    let old = map.to_toml().replace("interpolation = \"linear\"\n", "");
    let back = FrequencyMap::parse(&old, "m.toml").unwrap();
    assert_eq!(back.meta.interpolation, Interpolation::Cubic, "the default");
    let bad = map.to_toml().replace("\"linear\"", "\"quintic\"");
    let e = error_of(&bad);
    assert!(e.contains("interpolation"), "{e}");
}

#[test]
fn beyond_the_margin_is_refused_unless_allowed() {
    let map = bilinear_map(&[]);
    let e = map.at(&[45.0, 105.0], Some(10.0)).unwrap_err();
    assert!(matches!(e, MapError::Outside { joint: 2, .. }), "{e}");
    assert!(e.to_string().contains("15.0° outside the map"), "{e}");
    assert!(map.at(&[45.0, 105.0], None).is_ok());
    assert!(matches!(map.at(&[45.0], None), Err(MapError::Mismatch(_))));
}

#[test]
fn missing_nodes_are_filled_from_their_neighbours() {
    // A corner, an edge and an inner node missing: a bilinear field is filled exactly.
    let map = bilinear_map(&[0, 4, 11]);
    assert_eq!(map.node(4)[0], None, "stored as missing");
    for &(a, b) in &[
        (0.0, 0.0),
        (30.0, 45.0),
        (90.0, 90.0),
        (15.0, 20.0),
        (75.0, 70.0),
    ] {
        let e = map.at(&[a, b], None).unwrap()[0].unwrap();
        assert!(
            (e.freq_hz - truth(a, b)).abs() < 1e-9,
            "({a}, {b}): {}",
            e.freq_hz
        );
    }
    // A mode never measured anywhere is absent, not invented.
    let axes = vec![vec![0.0, 90.0]];
    let nodes = vec![vec![mode(2.0, 0.02), None], vec![mode(3.0, 0.02), None]];
    let map = FrequencyMap::new(meta(axes, 2), nodes).unwrap();
    let e = map.at(&[45.0], None).unwrap();
    assert!((e[0].unwrap().freq_hz - 2.5).abs() < 1e-12);
    assert_eq!(e[1], None);
}

#[test]
fn any_number_of_joints() {
    let axes = vec![vec![0.0, 10.0], vec![0.0, 10.0, 20.0], vec![5.0]];
    let nodes = grid_points(&axes)
        .iter()
        .map(|p| vec![mode(1.0 + 0.1 * p[0] + 0.05 * p[1], 0.02)])
        .collect();
    let map = FrequencyMap::new(meta(axes, 1), nodes).unwrap();
    let e = map.at(&[5.0, 15.0, 5.0], Some(0.0)).unwrap()[0].unwrap();
    assert!((e.freq_hz - 2.25).abs() < 1e-12);
    let back = FrequencyMap::parse(&map.to_toml(), "m.toml").unwrap();
    assert_eq!(back, map);
}

#[test]
fn a_map_survives_a_round_trip_exactly() {
    let mut map = bilinear_map(&[3, 7]);
    map.set_correction(Correction {
        pose_deg: vec![45.0, 45.0],
        freq_factor: vec![1.013, 0.987],
        k0: vec![0.93, 0.88],
        trials: 21,
        score_before_mm: 12.5,
        score_after_mm: 3.25,
    });
    let text = map.to_toml();
    assert!(text.contains("missing = true"), "{text}");
    assert_eq!(FrequencyMap::parse(&text, "m.toml").unwrap(), map);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.toml");
    map.save(&path).unwrap();
    assert_eq!(FrequencyMap::load(&path).unwrap(), map);
    // The workbench's autosave and a survey's map go through `save`: never through a link.
    let victim = dir.path().join("victim.txt");
    std::fs::write(&victim, "precious").unwrap();
    let link = dir.path().join("linked.toml");
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let e = map.save(&link).unwrap_err();
    assert!(e.to_string().contains("symbolic link"), "{e}");
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious");
}

#[test]
fn corrections_apply_near_their_pose_and_fade() {
    let mut map = bilinear_map(&[]);
    map.set_correction(Correction {
        pose_deg: vec![45.0, 45.0],
        freq_factor: vec![1.1, 0.9],
        k0: vec![0.8, 0.7],
        trials: 10,
        score_before_mm: 1.0,
        score_after_mm: 0.5,
    });
    let (factor, k0, w) = map.correction_at(&[45.0, 45.0]).unwrap();
    assert_eq!((factor, k0, w), (vec![1.1, 0.9], vec![0.8, 0.7], 1.0));
    let (_, _, w) = map.correction_at(&[45.0, 60.0]).unwrap();
    assert!(w > 0.0 && w < 1.0);
    assert_eq!(map.correction_at(&[0.0, 0.0]), None);
}

#[test]
fn what_moves_taught_survives_a_round_trip_and_a_bad_model_is_named() {
    let mut map = bilinear_map(&[]);
    map.learned.learn(crate::map::learned::Observation {
        from_deg: vec![10.0, 20.0],
        to_deg: vec![70.0, 40.0],
        shaped_log_factor: vec![0.03, -0.03],
        score_mm: vec![1.5, 0.25],
        order: vec![1.0, 0.5],
    });
    map.learned.theta[1] = vec![-0.02, 0.0, 0.01, 0.0, 0.0];
    let text = map.to_toml();
    assert!(text.contains("[learned]"), "{text}");
    assert_eq!(FrequencyMap::parse(&text, "m.toml").unwrap(), map);
    // Learned on the way there and back.
    let f = map.learned.log_factor(1, &[0.0, 0.0], &[0.0, 90.0]);
    assert!((f - (-0.02 + 0.01)).abs() < 1e-12, "{f}");
    let short = text.replace("[-0.02, 0.0, 0.01, 0.0, 0.0]", "[-0.02, 0.0]");
    let e = error_of(&short);
    assert!(e.contains("bad.toml") && e.contains("learned.theta"), "{e}");
    let nan = text.replace("score_mm = [1.5, 0.25]", "score_mm = [1.5, -1.0]");
    let e = error_of(&nan);
    assert!(e.contains("learned.observations.0.score_mm"), "{e}");
    // A map nothing was learned into has no [learned] table.
    assert!(!bilinear_map(&[]).to_toml().contains("learned"));
}

fn error_of(text: &str) -> String {
    FrequencyMap::parse(text, "bad.toml")
        .unwrap_err()
        .to_string()
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn malformed_maps_name_file_line_and_key() {
    let good = bilinear_map(&[]).to_toml();
    let text = good.replacen(
        "axes_deg = [[0.0, 30.0, 60.0, 90.0]",
        "axes_deg = [[0.0, 60.0, 30.0, 90.0]",
        1,
    );
    let e = error_of(&text);
    assert!(
        e.starts_with(&format!(
            "bad.toml:{}: key 'map.axes_deg': ",
            line_of(&text, "axes_deg")
        )),
        "{e}"
    );
    assert!(e.contains("not strictly increasing"), "{e}");

    let first = good.find("freq_hz = ").unwrap();
    let end = first + good[first..].find('\n').unwrap();
    let text = format!("{}freq_hz = -1.0{}", &good[..first], &good[end..]);
    let e = error_of(&text);
    assert!(
        e.starts_with("bad.toml:") && e.contains("key 'nodes.0.modes'"),
        "{e}"
    );
    assert!(e.contains("frequency must be within 0.05–500 Hz"), "{e}");

    let text = good.replacen("joints = [\"j0\", \"j1\"]", "joints = [\"j0\"]", 1);
    let e = error_of(&text);
    assert!(
        e.contains("key 'map.joints'") && e.contains("1 joint names for 2 axes"),
        "{e}"
    );

    let text = good.replacen("pose_deg = [0.0, 45.0]", "pose_deg = [0.0, 40.0]", 1);
    let e = error_of(&text);
    assert!(
        e.starts_with(&format!(
            "bad.toml:{}: key 'nodes.1.pose_deg'",
            line_of(&text, "[0.0, 40.0]")
        )),
        "{e}"
    );

    let e = error_of("[map]\nprofile = 3\n");
    assert!(e.starts_with("bad.toml:2: key 'map.profile': "), "{e}");
    let cut = &good[..good.rfind("[[nodes]]").unwrap()];
    assert!(error_of(cut).contains("the grid has 12 points but the file has 11 [[nodes]]"));

    let map = bilinear_map(&[]);
    let e = map
        .check_joints(&["a".into(), "b".into(), "c".into()])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("the map has 2 joints (j0, j1), the profile 3"),
        "{e}"
    );
}

#[test]
fn the_grid_size_is_checked_before_the_grid_is_built() {
    // 40 axes of two angles in under 1 KB: 2⁴⁰ points if the grid were built first.
    let axes = vec![vec![0.0, 1.0]; 40];
    let mut text = bilinear_map(&[]).to_toml();
    let start = text.find("axes_deg = ").unwrap();
    let end = start + text[start..].find('\n').unwrap();
    text.replace_range(start..end, &format!("axes_deg = {axes:?}"));
    let joints: Vec<String> = (0..40).map(|j| format!("\"j{j}\"")).collect();
    let text = text.replacen(
        "joints = [\"j0\", \"j1\"]",
        &format!("joints = [{}]", joints.join(", ")),
        1,
    );
    let e = error_of(&text);
    assert!(
        e.contains("key 'map.axes_deg'") && e.contains("40 axes"),
        "{e}"
    );
    // The same bound when a map is built in memory (a survey's).
    let mut m = meta(axes, 1);
    assert!(
        FrequencyMap::new(m.clone(), vec![])
            .unwrap_err()
            .to_string()
            .contains("40 axes")
    );
    m.axes_deg = vec![(0..40).map(f64::from).collect(); 2];
    m.joints.truncate(2);
    assert!(
        FrequencyMap::new(m, vec![])
            .unwrap_err()
            .to_string()
            .contains("1600 points")
    );
}

#[test]
fn node_values_must_be_designable() {
    let mut nodes = bilinear_map(&[]).nodes().to_vec();
    nodes[3][1] = mode(1e-300, 0.02);
    let e = FrequencyMap::new(
        meta(vec![vec![0.0, 30.0, 60.0, 90.0], vec![0.0, 45.0, 90.0]], 2),
        nodes,
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            BuildError::Mode {
                node: 3,
                mode: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .starts_with("node 3, mode 2: frequency must be within"),
        "{e}"
    );
    let good = bilinear_map(&[]).to_toml();
    let first = good.find("damping = ").unwrap();
    let end = first + good[first..].find('\n').unwrap();
    let text = format!(
        "{}damping = 0.9999999999999999{}",
        &good[..first],
        &good[end..]
    );
    let e = error_of(&text);
    assert!(
        e.contains("key 'nodes.0.modes'") && e.contains("0.9999999999999999"),
        "{e}"
    );
}

/// A map file's error names this file and a line within it.
fn assert_located(text: &str) {
    let lines = text.lines().count().max(1);
    match FrequencyMap::parse(text, "fuzz.toml") {
        Ok(map) => {
            // Whatever loads is usable: every node designable, the grid within bounds.
            assert!(map.nodes().len() <= MAX_NODES);
            for node in map.nodes() {
                for m in node.iter().flatten() {
                    assert!(check_mode(m).is_ok());
                }
            }
        }
        Err(MapError::Invalid(e)) => {
            assert_eq!(e.origin, "fuzz.toml");
            assert!(
                (1..=lines + 1).contains(&e.line),
                "line {} of {lines}: {e}",
                e.line
            );
        }
        Err(e) => panic!("an unlocated error: {e}"),
    }
}

proptest::proptest! {
    #![proptest_config(crate::testing::proptest_cases(200))]

    #[test]
    fn arbitrary_text_never_panics_and_errors_are_located(text in "(?s).{0,400}") {
        assert_located(&text);
    }

    /// A good map with its numbers, lines and keys mutated: 40 axes, 1e-300 Hz, NaN, cuts.
    #[test]
    fn mutated_maps_never_panic_and_errors_are_located(
        edits in proptest::collection::vec((0usize..200, 0usize..9), 1..5),
    ) {
        let mut lines: Vec<String> =
            bilinear_map(&[2]).to_toml().lines().map(String::from).collect();
        for (at, how) in edits {
            let at = at % lines.len();
            let line = &lines[at];
            let key = line.split('=').next().unwrap_or("").trim().to_string();
            lines[at] = match how {
                0 => String::new(),
                1 => format!("{key} = 1e-300"),
                2 => format!("{key} = nan"),
                3 => format!("{key} = 1e308"),
                4 => format!("{key} = -0.0"),
                5 => format!("axes_deg = {:?}", vec![vec![0.0, 1.0]; 40]),
                6 => "[[nodes]]".into(),
                7 => line.replace(", ", ",").replace(']', ", 1e9]"),
                _ => format!("{line}{line}"),
            };
        }
        assert_located(&lines.join("\n"));
    }
}

#[test]
fn warnings_name_another_profile_and_every_filled_node() {
    assert!(bilinear_map(&[]).warnings("sim").is_empty());
    // Nodes 1 and 5 of the 4 × 3 grid: (0°, 45°) and (30°, 90°).
    let map = bilinear_map(&[1, 5]);
    assert_eq!(
        map.warnings("bench"),
        [
            "the map was surveyed under profile 'sim', not 'bench' (this run's)",
            "mode 1 is missing at 2 of 12 nodes, filled in from their neighbours: (0°, 45°), (30°, 90°)",
        ]
    );
    // Many missing nodes are counted past the first few; a mode found nowhere is told as such.
    let axes = vec![(0..12).map(|i| f64::from(i) * 5.0).collect::<Vec<_>>()];
    let nodes = (0..12)
        .map(|i| vec![if i < 2 { mode(2.0, 0.02) } else { None }, None])
        .collect();
    let map = FrequencyMap::new(meta(axes, 2), nodes).unwrap();
    assert_eq!(
        map.warnings("sim"),
        [
            "mode 1 is missing at 10 of 12 nodes, filled in from their neighbours: (10°), (15°), \
             (20°), (25°), (30°), (35°), (40°), (45°), and 2 more",
            "mode 2 is missing at every node: no shaper is designed for it",
        ]
    );
}
