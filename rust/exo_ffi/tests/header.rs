//! `include/exo.h` is what cbindgen generates from the crate now (regenerate it with
//! `EXO_UPDATE_HEADER=1 cargo test -p exo_ffi --test header`).

use std::path::Path;

#[test]
fn the_committed_header_is_cbindgens_current_output() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
    let bindings = cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .expect("cbindgen reads the crate");
    let mut generated = Vec::new();
    bindings.write(&mut generated);
    let path = dir.join("include/exo.h");
    if std::env::var_os("EXO_UPDATE_HEADER").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/exo.h is out of date: EXO_UPDATE_HEADER=1 cargo test -p exo_ffi --test header"
    );
}
