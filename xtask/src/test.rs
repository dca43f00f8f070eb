//! `cargo xtask test`: what the tests need that a Rust toolchain does not bring, installed
//! when it is absent (a mosquitto broker, Python's paho-mqtt for the protocol's example
//! publisher), then `cargo test --workspace --features vistr/kafka` (the CLI's optional
//! Kafka fleet worker included, tested on librdkafka's mock cluster). A missing piece that
//! cannot be installed fails the run: no test is skipped in silence.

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
    Ok(status.success())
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
    let root = Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.starts_with(b"0\n"));
    let apt = |args: &[&str]| -> bool {
        let mut command = if root { Command::new("apt-get") } else { Command::new("sudo") };
        if !root {
            command.args(["-n", "apt-get"]);
        }
        command.args(args).env("DEBIAN_FRONTEND", "noninteractive").status().is_ok_and(|s| s.success())
    };
    // The package lists may be missing or stale on a fresh machine.
    if !apt(&["install", "-y", "mosquitto"]) {
        apt(&["update"]);
        apt(&["install", "-y", "mosquitto"]);
    }
    match mosquitto() {
        Some(path) => {
            eprintln!("== mosquitto installed: {}", path.display());
            Ok(())
        }
        None => bail!(
            "mosquitto is not installed and `apt-get install -y mosquitto` failed{}; install it and run again",
            if root { "" } else { " (it needs root, or sudo without a password)" }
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
