//! `cargo xtask test`: what the tests need that a Rust toolchain does not bring, installed
//! when it is absent (a mosquitto broker, Python's paho-mqtt for the protocol's example
//! publisher), then `cargo test --workspace --features vistr/kafka` (the CLI's optional
//! Kafka fleet worker included, tested on librdkafka's mock cluster), then the Python
//! package's tests (crates/vistr-py: pytest, and its README's walk-through) in a virtualenv
//! under the target folder. A missing piece that cannot be installed fails the run: no test
//! is skipped in silence.
//!
//! The Python tests run against the release wheel maturin builds (`maturin build --release`,
//! then `pip install` into the virtualenv), what `pip install ./crates/vistr-py` gives a user:
//! about 3 more minutes cold after xtask's own release build, because the wheel's dependency
//! features differ from every other build's (docs/performance.md). `VISTR_PY_WHEEL=0` skips
//! the wheel while iterating: the tests then import the extension module `cargo test
//! --workspace` has just built (`target/debug/deps/lib_vistr.so`), staged beside the
//! package's Python files.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

/// Where Debian and others put the broker, besides PATH.
const MOSQUITTO_PLACES: [&str; 3] = ["/usr/sbin/mosquitto", "/usr/bin/mosquitto", "/usr/local/sbin/mosquitto"];

/// Installs what is missing, then runs the workspace's tests with `args` added.
pub fn run(args: &[String]) -> Result<bool> {
    ensure_mosquitto()?;
    ensure_paho()?;
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    // The CLI's optional Kafka fleet worker is tested too (its librdkafka builds offline).
    eprintln!("== cargo test --workspace --features vistr/kafka {}", args.join(" "));
    let status = Command::new(cargo)
        .args(["test", "--workspace", "--features", "vistr/kafka"])
        .args(args)
        .status()
        .context("cannot run cargo test")?;
    if !status.success() {
        return Ok(false);
    }
    python_tests()
}

/// The broker's binary, if installed.
pub fn mosquitto() -> Option<PathBuf> {
    MOSQUITTO_PLACES.iter().map(Path::new).find(|p| p.exists()).map(Path::to_path_buf).or_else(|| {
        let found = Command::new("sh").args(["-c", "command -v mosquitto"]).output().ok()?;
        let path = String::from_utf8(found.stdout).ok()?.trim().to_string();
        (!path.is_empty()).then(|| PathBuf::from(path))
    })
}

fn ensure_mosquitto() -> Result<()> {
    if let Some(path) = mosquitto() {
        eprintln!("== mosquitto: {}", path.display());
        return Ok(());
    }
    eprintln!("== mosquitto is absent: apt-get install -y mosquitto");
    install_with_apt("mosquitto");
    match mosquitto() {
        Some(path) => {
            eprintln!("== mosquitto installed: {}", path.display());
            Ok(())
        }
        None => bail!(
            "mosquitto is not installed and `apt-get install -y mosquitto` failed{}; install it and run again",
            if is_root() { "" } else { " (it needs root, or sudo without a password)" }
        ),
    }
}

fn python_has_paho() -> bool {
    Command::new("python3").args(["-c", "import paho.mqtt.client"]).output().is_ok_and(|o| o.status.success())
}

fn ensure_paho() -> Result<()> {
    if python_has_paho() {
        return Ok(());
    }
    eprintln!("== Python's paho-mqtt is absent: python3 -m pip install paho-mqtt");
    let pip = |extra: &[&str]| {
        Command::new("python3")
            .args(["-m", "pip", "install", "--quiet", "paho-mqtt>=2,<3"])
            .args(extra)
            .status()
            .is_ok_and(|s| s.success())
    };
    // A distribution's own Python refuses pip unless told (PEP 668).
    if !pip(&[]) {
        pip(&["--break-system-packages"]);
    }
    if python_has_paho() {
        Ok(())
    } else {
        bail!("python3 cannot import paho.mqtt and `python3 -m pip install paho-mqtt` failed; install it and run again")
    }
}

fn is_root() -> bool {
    Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.starts_with(b"0\n"))
}

/// `apt-get install -y PACKAGE` (as root, or with `sudo -n`), updating the package lists and
/// trying again if the first attempt fails; whether it succeeded.
fn install_with_apt(package: &str) -> bool {
    let root = is_root();
    let apt = |args: &[&str]| -> bool {
        let mut command = if root { Command::new("apt-get") } else { Command::new("sudo") };
        if !root {
            command.args(["-n", "apt-get"]);
        }
        command.args(args).env("DEBIAN_FRONTEND", "noninteractive").status().is_ok_and(|s| s.success())
    };
    // The package lists may be missing or stale on a fresh machine.
    apt(&["install", "-y", package]) || {
        apt(&["update"]);
        apt(&["install", "-y", package])
    }
}

/// Where cargo builds.
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR").map_or_else(|| PathBuf::from("target"), PathBuf::from)
}

/// The Python package's sources.
const PY_CRATE: &str = "crates/vistr-py";

/// What the Python tests import and run, beyond the package itself.
const PY_PACKAGES: [(&str, &str); 3] =
    [("numpy", "numpy>=1.21"), ("pytest", "pytest>=7"), ("matplotlib", "matplotlib>=3.5")];

/// The Python package's tests: a virtualenv with numpy, pytest and matplotlib, the package
/// (the debug extension module staged, or the release wheel installed), then pytest on
/// crates/vistr-py/tests, which also runs the README's walk-through.
fn python_tests() -> Result<bool> {
    let started = std::time::Instant::now();
    let target = target_dir();
    let python = ensure_venv(&target.join("python-venv"))?;
    let wheel = std::env::var_os("VISTR_PY_WHEEL").is_none_or(|v| v != "0");
    let mut wanted: Vec<(&str, &str)> = PY_PACKAGES.to_vec();
    if wheel {
        wanted.push(("maturin", "maturin>=1.9.4,<2"));
    }
    ensure_python_packages(&python, &wanted)?;
    let mut pytest = Command::new(&python);
    if wheel {
        install_wheel(&python, &target)?;
    } else {
        let staged = stage_debug_module(&target)?;
        pytest.env("PYTHONPATH", std::fs::canonicalize(&staged).unwrap_or(staged));
    }
    let vistr_bin = target.join("debug").join(if cfg!(windows) { "vistr.exe" } else { "vistr" });
    eprintln!("== pytest {PY_CRATE}/tests ({})", if wheel { "the release wheel" } else { "the debug module" });
    let status = pytest
        .args(["-m", "pytest", "-q", &format!("{PY_CRATE}/tests")])
        .env("MPLBACKEND", "Agg")
        .env("VISTR_BIN", std::fs::canonicalize(&vistr_bin).unwrap_or(vistr_bin))
        .status()
        .context("cannot run pytest")?;
    eprintln!("== the Python step took {:.0} s", started.elapsed().as_secs_f64());
    Ok(status.success())
}

/// The virtualenv's interpreter, creating the virtualenv if needed (Debian's python3 needs
/// python3-venv for it, installed with apt-get when absent).
fn ensure_venv(venv: &Path) -> Result<PathBuf> {
    let python = if cfg!(windows) { venv.join("Scripts").join("python.exe") } else { venv.join("bin").join("python") };
    if python.exists() {
        return Ok(python);
    }
    let create = || Command::new("python3").args(["-m", "venv"]).arg(venv).status().is_ok_and(|s| s.success());
    eprintln!("== python3 -m venv {}", venv.display());
    if !create() {
        // A half-made virtualenv (no pip without ensurepip) is removed before trying again.
        let _ = std::fs::remove_dir_all(venv);
        eprintln!("== python3 cannot create a virtualenv: apt-get install -y python3-venv");
        if !(install_with_apt("python3-venv") && create()) {
            bail!(
                "`python3 -m venv {}` failed and python3-venv could not be installed{}; install it and run again",
                venv.display(),
                if is_root() { "" } else { " (apt-get needs root, or sudo without a password)" }
            );
        }
    }
    if !python.exists() {
        bail!("the virtualenv {} has no interpreter at {}", venv.display(), python.display());
    }
    Ok(python)
}

/// `pip install` of the `(module, requirement)` pairs whose module does not import.
fn ensure_python_packages(python: &Path, wanted: &[(&str, &str)]) -> Result<()> {
    let imports = |module: &str| {
        Command::new(python).args(["-c", &format!("import {module}")]).output().is_ok_and(|o| o.status.success())
    };
    let missing: Vec<&str> = wanted.iter().filter(|(m, _)| !imports(m)).map(|(_, r)| *r).collect();
    if missing.is_empty() {
        return Ok(());
    }
    eprintln!("== pip install {} (into the virtualenv)", missing.join(" "));
    let ok = Command::new(python)
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check"])
        .args(&missing)
        .status()
        .is_ok_and(|s| s.success());
    let still: Vec<&str> = wanted.iter().filter(|(m, _)| !imports(m)).map(|(m, _)| *m).collect();
    if !ok || !still.is_empty() {
        bail!(
            "`pip install {}` failed (it needs PyPI); install them in {} and run again",
            missing.join(" "),
            python.display()
        );
    }
    Ok(())
}

/// The package's Python files with the extension module `cargo test --workspace` built, in
/// `target/python-debug/vistr`; returns the folder to put on PYTHONPATH.
fn stage_debug_module(target: &Path) -> Result<PathBuf> {
    let (built, name) = if cfg!(target_os = "macos") {
        ("lib_vistr.dylib", "_vistr.abi3.so")
    } else if cfg!(windows) {
        ("_vistr.dll", "_vistr.pyd")
    } else {
        ("lib_vistr.so", "_vistr.abi3.so")
    };
    // A library built for tests stays in deps/ (it is not copied up to target/debug).
    let module = target.join("debug").join("deps").join(built);
    if !module.exists() {
        bail!("{} is missing: `cargo test --workspace` builds it (crates/vistr-py)", module.display());
    }
    let staged = target.join("python-debug");
    let package = staged.join("vistr");
    std::fs::create_dir_all(&package).with_context(|| package.display().to_string())?;
    let sources = Path::new(PY_CRATE).join("python").join("vistr");
    for entry in std::fs::read_dir(&sources).with_context(|| sources.display().to_string())? {
        let path = entry?.path();
        if path.is_file() {
            let to = package.join(path.file_name().expect("a file name"));
            std::fs::copy(&path, &to).with_context(|| format!("{} -> {}", path.display(), to.display()))?;
        }
    }
    let to = package.join(name);
    // Copied to a new file and renamed: an interpreter may have the old one mapped.
    let tmp = package.join(format!("{name}.tmp"));
    std::fs::copy(&module, &tmp).with_context(|| format!("{} -> {}", module.display(), tmp.display()))?;
    std::fs::rename(&tmp, &to).with_context(|| to.display().to_string())?;
    eprintln!("== the Python package: {} with {}", package.display(), module.display());
    Ok(staged)
}

/// `maturin build --release` into `target/wheels`, then `pip install` of that wheel.
fn install_wheel(python: &Path, target: &Path) -> Result<()> {
    let wheels = target.join("wheels");
    let _ = std::fs::remove_dir_all(&wheels);
    let maturin = python.with_file_name(if cfg!(windows) { "maturin.exe" } else { "maturin" });
    let started = std::time::Instant::now();
    eprintln!("== maturin build --release ({PY_CRATE})");
    let built = Command::new(&maturin)
        .args(["build", "--release", "--manifest-path", &format!("{PY_CRATE}/Cargo.toml"), "--out"])
        .arg(&wheels)
        .status()
        .is_ok_and(|s| s.success());
    if !built {
        bail!("`maturin build --release` of {PY_CRATE} failed");
    }
    eprintln!("== the wheel took {:.0} s", started.elapsed().as_secs_f64());
    let wheel = std::fs::read_dir(&wheels)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .with_context(|| format!("no wheel in {}", wheels.display()))?;
    let installed = Command::new(python)
        .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--force-reinstall", "--no-deps"])
        .arg(&wheel)
        .status()
        .is_ok_and(|s| s.success());
    if !installed {
        bail!("`pip install {}` failed", wheel.display());
    }
    Ok(())
}
