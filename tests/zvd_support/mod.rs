//! A ZVD move recorded under the built-in sim profile (whose default shaper is ZVD), and a copy
//! of that profile whose default is ZV: the case where a recording must name its own shaper.

use std::path::Path;
use std::process::Command;

/// In `dir`: a 3 × 3 survey's map, the recording `zvd.mcap` of a shaped move to (45°, 45°) and
/// the profile `zv.toml`; their paths (recording, profile).
pub fn zvd_recording_and_zv_profile(dir: &Path) -> (String, String) {
    let quell = env!("CARGO_BIN_EXE_quell");
    let at = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let run = |args: &[&str]| {
        let out = Command::new(quell).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let map = at("map.toml");
    run(&[
        "survey",
        "--grid",
        "0,45,90;0,45,90",
        "--out",
        &map,
        "--quiet",
    ]);
    run(&[
        "move",
        "--to",
        "45,45",
        "--map",
        &map,
        "--record",
        &at("zvd.mcap"),
    ]);
    let sim =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("profiles/sim.toml"))
            .unwrap();
    assert!(
        sim.contains("type = \"zvd\""),
        "the sim profile shapes with ZVD"
    );
    std::fs::write(
        at("zv.toml"),
        sim.replace("type = \"zvd\"", "type = \"zv\""),
    )
    .unwrap();
    (at("zvd.mcap"), at("zv.toml"))
}
