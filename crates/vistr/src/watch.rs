//! `vistr watch`: live feeds through fitted detectors until the feeds end or a signal
//! stops it.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use vistr_live::config::{check_skew, parse_angle_unit};
use vistr_live::{CellConfig, FeedSpec, FollowSettings, WatchConfig};

use crate::WatchArgs;

/// Runs the command.
pub fn run(args: WatchArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => WatchConfig::load(path)?,
        None => one_cell(&args)?,
    };
    if !(args.grace.is_finite() && args.grace >= 0.0) {
        bail!("--grace {}: must be a number of seconds, 0 or more", args.grace);
    }
    let follow = FollowSettings { grace: Duration::from_secs_f64(args.grace), ..FollowSettings::default() };
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::SeqCst)).context("cannot handle SIGINT and SIGTERM")?;
    }
    let log: vistr_live::WatchLog = Arc::new(|line: &str| eprintln!("{line}"));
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
    Ok(WatchConfig { out: out.clone(), client_id: args.client_id.clone(), cells: vec![cell] })
}
