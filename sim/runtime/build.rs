//! Fingerprints the code that plans traps (the acoustics crate, the level table), so a trap
//! plan cached on disk by another build of it is never taken for this one's.

use std::path::Path;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let sources = [
        root.join("../../acoustics/src"),
        root.join("src/levitation.rs"),
    ];
    let mut files = Vec::new();
    for s in &sources {
        println!("cargo:rerun-if-changed={}", s.display());
        collect(s, &mut files);
    }
    files.sort();
    // FNV-1a over the files' names and contents.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for f in &files {
        let name = f.strip_prefix(root).unwrap_or(f).display().to_string();
        for b in name.bytes().chain(std::fs::read(f).unwrap_or_default()) {
            h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    println!("cargo:rustc-env=TRAP_PLANNER_FINGERPRINT={h:016x}");
}

fn collect(p: &Path, out: &mut Vec<std::path::PathBuf>) {
    match std::fs::read_dir(p) {
        Ok(entries) => entries.flatten().for_each(|e| collect(&e.path(), out)),
        Err(_) if p.extension().is_some_and(|e| e == "rs") => out.push(p.to_path_buf()),
        Err(_) => {}
    }
}
