//! The extension module is built by `cargo test --workspace` (this test depends on the
//! library target, so cargo builds it with the workspace's features), and it exports the
//! entry point CPython looks for. `cargo xtask test` then runs the Python tests in this
//! folder (pytest) on that very file.

use std::path::PathBuf;

/// The module cargo built next to the test binaries (`target/debug/deps/lib_vistr.so`: a
/// library built for tests is not copied up to `target/debug`).
fn module() -> PathBuf {
    let test = std::env::current_exe().expect("the test's path");
    let deps = test.parent().expect("target/debug/deps/<test>");
    let name = if cfg!(target_os = "macos") {
        "lib_vistr.dylib"
    } else if cfg!(windows) {
        "_vistr.dll"
    } else {
        "lib_vistr.so"
    };
    deps.join(name)
}

#[test]
fn the_module_is_built_and_exports_its_init_function() {
    let path = module();
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let symbol = b"PyInit__vistr";
    assert!(bytes.windows(symbol.len()).any(|w| w == symbol), "{} does not export PyInit__vistr", path.display());
}
