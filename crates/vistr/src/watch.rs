//! `vistr watch`: live feeds through fitted detectors until the feeds end or a signal
//! stops it.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use vistr_live::config::{check_skew, parse_angle_unit};
use vistr_live::{CellConfig, FeedSpec, FollowSettings, MqttSecurity, WatchConfig};

use crate::WatchArgs;

/// Runs the command.
pub fn run(args: WatchArgs) -> Result<()> {
    if let Some(models) = &args.models {
        return fleet(&args, models);
    }
    let config = match &args.config {
        Some(path) => WatchConfig::load(path)?,
        None => one_cell(&args)?,
    };
    if !(args.grace.is_finite() && args.grace >= 0.0) {
        bail!("--grace {}: must be a number of seconds, 0 or more", args.grace);
    }
    let follow = FollowSettings { grace: Duration::from_secs_f64(args.grace), ..FollowSettings::default() };
    let stop = stop_on_signals()?;
    let log = stderr_log();
    let names: Vec<&str> = config.cells.iter().map(|c| c.id.as_str()).collect();
    eprintln!("watching {} cell(s): {}", names.len(), names.join(", "));
    let outcomes = vistr_live::watch(&config, follow, &stop, log)?;
    for o in &outcomes {
        let c = o.counts;
        eprintln!(
            "cell {}: {} frames reported ({} degraded, {} alarms, {} feed lines or messages refused, {} duplicates), {}",
            o.cell,
            c.frames,
            c.degraded,
            c.alarms,
            c.refused,
            c.duplicates,
            if o.ended { "its feed ended" } else { "stopped, checkpointed" }
        );
    }
    Ok(())
}

/// The config of the one cell given by flags.
fn one_cell(args: &WatchArgs) -> Result<WatchConfig> {
    // clap requires these without --config.
    let (Some(model), Some(feed), Some(out), Some(checkpoint)) = (&args.model, &args.feed, &args.out, &args.checkpoint)
    else {
        bail!("give --model, --feed, --out and --checkpoint, or --config");
    };
    let feed = FeedSpec::parse(feed, Path::new("")).map_err(anyhow::Error::msg).context("--feed")?;
    let angle_unit = parse_angle_unit(&args.angle_unit).map_err(anyhow::Error::msg).context("--angle-unit")?;
    let max_skew_s = args.max_skew.map(check_skew).transpose().map_err(anyhow::Error::msg).context("--max-skew")?;
    let cell = CellConfig {
        id: args.cell.clone(),
        model: model.clone(),
        feed,
        checkpoint: checkpoint.clone(),
        angle_unit,
        max_skew_s,
    };
    vistr_live::protocol::check_cell_id(&cell.id).map_err(anyhow::Error::msg).context("--cell")?;
    let mqtt = MqttSecurity {
        ca_file: args.mqtt_ca.clone(),
        client_cert: args.mqtt_cert.clone(),
        client_key: args.mqtt_key.clone(),
        username: args.mqtt_username.clone(),
        password_file: args.mqtt_password_file.clone(),
    };
    let config = WatchConfig { out: out.clone(), client_id: args.client_id.clone(), cells: vec![cell], mqtt };
    config.mqtt.check(config.broker()).map_err(|(field, reason)| {
        let flag = match field {
            "ca_file" => "--mqtt-ca",
            "client_cert" => "--mqtt-cert",
            "client_key" => "--mqtt-key",
            _ => "--mqtt-username",
        };
        anyhow::anyhow!("{flag}: {reason}")
    })?;
    Ok(config)
}

/// A stop flag set by SIGINT and SIGTERM.
fn stop_on_signals() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)).context("cannot handle SIGINT and SIGTERM")?;
    Ok(stop)
}

/// A fleet worker on Kafka, until SIGINT or SIGTERM.
#[cfg(feature = "kafka")]
fn fleet(args: &WatchArgs, models: &Path) -> Result<()> {
    let Some(feed) = &args.feed else { bail!("--models needs --feed kafka://HOST:PORT") };
    let Some(rest) = feed.strip_prefix("kafka://") else {
        bail!("--feed {feed}: --models runs a fleet worker, whose feed is kafka://HOST:PORT[,HOST:PORT...][/PREFIX]")
    };
    let (brokers, prefix) = rest.split_once('/').unwrap_or((rest, vistr_live::protocol::DEFAULT_PREFIX));
    if brokers.is_empty() || prefix.is_empty() {
        bail!("--feed {feed}: give the bootstrap servers, as in kafka://127.0.0.1:9092");
    }
    if !(args.session_timeout.is_finite() && args.session_timeout >= 1.0) {
        bail!("--session-timeout {}: at least 1 second", args.session_timeout);
    }
    let mut settings = vistr_live::fleet::FleetSettings::new(brokers, models.to_path_buf());
    settings.prefix = prefix.to_string();
    settings.group = args.group.clone();
    settings.angle_unit = parse_angle_unit(&args.angle_unit).map_err(anyhow::Error::msg).context("--angle-unit")?;
    settings.max_skew_s =
        args.max_skew.map(check_skew).transpose().map_err(anyhow::Error::msg).context("--max-skew")?;
    settings.session_timeout = Duration::from_secs_f64(args.session_timeout);
    let stop = stop_on_signals()?;
    let log = stderr_log();
    eprintln!("fleet worker in group {} on {brokers}, topics {prefix}.*", settings.group);
    let counts = vistr_live::fleet::run_worker(&settings, &stop, log)?;
    eprintln!(
        "fleet worker: {} frames reported, {} messages refused, {} cell checkpoints, {} assignments; stopped, checkpointed",
        counts.frames, counts.refused, counts.checkpoints, counts.assignments
    );
    Ok(())
}

/// Without the `kafka` feature: refused, saying how to get it.
#[cfg(not(feature = "kafka"))]
fn fleet(_args: &WatchArgs, _models: &Path) -> Result<()> {
    bail!("this vistr was built without Kafka: build it with `cargo build --release -p vistr --features kafka`")
}

/// The watch's log on standard error. A closed standard error (its reader gone) must not
/// stop a detector that runs for months: what cannot be written is dropped.
fn stderr_log() -> vistr_live::WatchLog {
    Arc::new(|line: &str| {
        use std::io::Write;
        let _ = writeln!(std::io::stderr(), "{line}");
    })
}
