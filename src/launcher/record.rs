//! `pushswarm record`: records a run that this process did not start (a lab run, roles
//! on several hosts) into `run.mcap`, and when it ends writes `summary.json` and the
//! plots as `pushswarm run` does. It fetches the scenario from the run's coordinator,
//! watches the run as the launcher does ([`super::watch`]), and on Ctrl-C writes what it
//! has, with a failed summary if the run had not ended.

use super::watch::{progress_bar, watch, Event};
use super::{other, outputs, LaunchError, Ran, RunOutcome};
use crate::bus;
use crate::recorder::Recorder;
use crate::roles::STARTUP_PATIENCE;
use crate::session::BusOptions;
use protocol::keys::Keys;
use std::path::PathBuf;
use std::time::Duration;
use tokio::sync::mpsc;

/// What to record, from where.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// The run's name, the `<run>` of its keys.
    pub run: String,
    pub bus: BusOptions,
    pub out: PathBuf,
    pub progress: bool,
    /// Serve a live Foxglove view on this `host:port`.
    pub foxglove: Option<String>,
}

/// Records run `opts.run` until it ends (or Ctrl-C) and writes its outputs.
pub async fn record(opts: RecordOptions) -> Result<RunOutcome, LaunchError> {
    let keys = Keys::new(&opts.run)?;
    let s = bus::client(&opts.bus).await.map_err(other("session"))?;
    let (tx, mut rx) = mpsc::unbounded_channel::<Event>();
    // Subscribed before the scenario is fetched, so nothing after it is missed.
    let _samples =
        bus::forward(&s, &keys, keys.all(), tx.clone(), Event::Sample).await.map_err(other("subscription"))?;
    let _alive =
        bus::forward_liveliness(&s, keys.all_alive(), tx.clone(), Event::Alive).await.map_err(other("subscription"))?;
    let sc = bus::fetch_scenario(&s, &keys, STARTUP_PATIENCE).await.map_err(other("scenario"))?;
    std::fs::create_dir_all(&opts.out).map_err(other(&format!("cannot create {}", opts.out.display())))?;
    let json = serde_json::to_vec_pretty(&sc).map_err(other("scenario"))?;
    std::fs::write(opts.out.join("scenario.json"), json).map_err(other("cannot write scenario.json"))?;
    let mut recorder = Recorder::create(&opts.out.join("run.mcap"), keys.root(), &sc, crate::recorder::CLOCK_UNKNOWN)
        .map_err(other("recorder"))?;
    super::attach_live(&mut recorder, opts.foxglove.as_deref(), keys.root()).await?;
    let _signals = crate::roles::on_stop_signal(move || {
        let _ = tx.send(Event::Stop);
    });
    let bar = progress_bar(opts.progress, &sc)?;
    // A lab run is paced by the wall clock; this bounds a recording nobody stops.
    let wall_limit = Duration::from_secs_f64(120.0 + 10.0 * sc.time.limit_s);
    let w = watch(&mut rx, &mut recorder, &keys, &bar, wall_limit, Duration::ZERO, |_, _, _, _| Ok(None)).await?;
    drop(s);
    if let Some(l) = recorder.take_live() {
        tokio::time::sleep(crate::live::LINGER).await;
        l.stop().await;
    }
    outputs::write(
        &sc,
        keys.run(),
        &opts.out,
        Ran {
            recorder,
            failure: w.failure,
            wall_s: w.wall_s,
            processes: None,
            interrupted: w.interrupted,
            forged: w.forged,
        },
    )
}
