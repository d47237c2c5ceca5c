//! The seed inputs of every fuzz target, reproducibly: a valid snapshot of every lattice
//! variant (as a payload for the structure-aware mode and as a whole file), the parameter
//! presets and each parameter set of the seeds as RON, raw and PNG alpha masks (one PNG whose
//! header claims more pixels than it holds), and bake inputs on each lattice.

#![allow(dead_code)]

#[path = "hostile.rs"]
mod hostile;
#[path = "pictures.rs"]
mod pictures;
#[path = "seeds.rs"]
mod seeds;
#[path = "snapshot.rs"]
mod snapshot;

use std::path::Path;

/// The seeds, as (target, name, bytes).
pub fn seed_inputs() -> Vec<(&'static str, String, Vec<u8>)> {
    let mut out = Vec::new();
    for (name, bytes) in seeds::snapshots() {
        out.push((
            "snapshot",
            format!("{name}-payload"),
            snapshot::input_of(&bytes),
        ));
        out.push((
            "snapshot",
            format!("{name}-raw"),
            [&[0u8][..], &bytes].concat(),
        ));
    }
    let mut texts = vec![
        (
            "default".to_string(),
            bevy_mudcrack::SimParams::default().to_ron(),
        ),
        (
            "partial".to_string(),
            "(alpha: 0.8, stiffness: (min: 1.0, max: 2.0))".to_string(),
        ),
        ("empty".to_string(), "()".to_string()),
    ];
    for (name, params) in seeds::params() {
        texts.push((name.to_string(), params.to_ron()));
    }
    for path in presets_files() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        texts.push((name, std::fs::read_to_string(&path).unwrap()));
    }
    for (name, text) in texts {
        out.push(("params_ron", name.clone(), text.clone().into_bytes()));
        out.push(("mud_params_asset", name, text.into_bytes()));
    }
    // Raw alpha: mode 0, threshold, the grid's three bytes, width and height, the values.
    let mut raw = vec![0u8, 128, 11, 9, 0];
    raw.extend_from_slice(&4u32.to_le_bytes());
    raw.extend_from_slice(&3u32.to_le_bytes());
    raw.extend((0..12).map(|i| (i * 23) as u8));
    out.push(("alpha_mask", "raw-4x3".into(), raw));
    let png = pictures::png(6, 4);
    for (name, picture) in [
        ("png-6x4", png.clone()),
        (
            "png-claims-60x40",
            pictures::with_claimed_size(&png, 60, 40),
        ),
    ] {
        out.push((
            "alpha_mask",
            name.into(),
            [&[1u8, 100, 9, 7, 5][..], &picture].concat(),
        ));
    }
    // Bake: each lattice, small maps, then with points moved a little, every fifth spring
    // broken and break times.
    for (index, (_, lattice)) in seeds::lattices().iter().enumerate() {
        for flags in [0u8, 4 | 16 | 32] {
            let mut input = vec![index as u8, flags];
            input.extend_from_slice(&31u32.to_le_bytes());
            input.extend_from_slice(&17u32.to_le_bytes());
            input.push(2);
            if flags != 0 {
                for i in 0..lattice.point_count() {
                    input.push(1);
                    input.extend_from_slice(&(0.01 * (i % 7) as f32).to_le_bytes());
                    input.extend_from_slice(&(-0.02f32).to_le_bytes());
                }
                input.extend((0..lattice.spring_count()).map(|i| u8::from(i % 5 == 0)));
                for i in 0..lattice.spring_count() {
                    input.extend_from_slice(&(0.1 * i as f32).to_le_bytes());
                }
            }
            out.push(("bake", format!("lattice-{index}-flags-{flags}"), input));
        }
    }
    out
}

/// The crate's parameter presets (assets/presets), from the main crate's directory or the fuzz
/// crate's inside it.
fn presets_files() -> Vec<std::path::PathBuf> {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files: Vec<_> = ["assets/presets", "../assets/presets"]
        .iter()
        .filter_map(|dir| std::fs::read_dir(manifest.join(dir)).ok())
        .flat_map(|entries| entries.filter_map(|e| Some(e.ok()?.path())))
        .collect();
    files.sort();
    files
}

/// The inputs that once failed (or that the issue reported), as (target, name, bytes): the
/// `snapshot` target's raw mode (0) and the file.
pub fn regression_inputs() -> Vec<(&'static str, String, Vec<u8>)> {
    (hostile::oversized_cut_grids().into_iter())
        .chain(hostile::bad_periodic_meshes())
        .map(|(name, bytes)| ("snapshot", name, [&[0u8][..], &bytes].concat()))
        .collect()
}

/// Writes every seed into `fuzz/corpus/<target>/seed-<name>` and every regression input into
/// `fuzz/regressions/<target>/<name>`, under `fuzz`; returns how many files.
pub fn write_seeds(fuzz: &Path) -> std::io::Result<usize> {
    let seeds = seed_inputs()
        .into_iter()
        .map(|(t, n, b)| ("corpus", t, format!("seed-{n}"), b));
    let regressions = regression_inputs()
        .into_iter()
        .map(|(t, n, b)| ("regressions", t, n, b));
    let mut written = 0;
    for (kind, target, name, bytes) in seeds.chain(regressions) {
        let dir = fuzz.join(kind).join(target);
        std::fs::create_dir_all(&dir)?;
        std::fs::write(dir.join(name), bytes)?;
        written += 1;
    }
    Ok(written)
}
