//! `pitlane view`: a recorded dataset in Rerun, the world replayed.

use crate::data::lerobot::Dataset;
use std::path::PathBuf;

// The arguments of `pitlane view`.
#[derive(clap::Args)]
pub struct ViewArgs {
    pub dir: PathBuf,
    /// Only this episode.
    #[arg(long)]
    pub episode: Option<i64>,
    /// Write an .rrd file instead of spawning a viewer.
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Stream to a running viewer (default URL if none given).
    #[arg(long, num_args = 0..=1, default_missing_value = "")]
    pub connect: Option<String>,
}

pub fn view(o: ViewArgs) -> anyhow::Result<()> {
    use crate::telemetry::RerunTarget;
    let mut targets: Vec<RerunTarget> = o.save.into_iter().map(RerunTarget::Save).collect();
    match o.connect.as_deref() {
        Some("") => targets.push("connect".parse().map_err(anyhow::Error::msg)?),
        Some(url) => targets.push(RerunTarget::Connect(url.to_string())),
        None => {}
    }
    let dataset = Dataset::open(&o.dir)?;
    if targets.is_empty() {
        targets.push(RerunTarget::Spawn);
    }
    let streams = crate::telemetry::Streams::open(&targets)?;
    let viewed = crate::telemetry::view::view(&dataset, o.episode, &streams)?;
    let rrd = streams.finish()?;
    for v in &viewed {
        println!("episode {}: {} frames, world replayed for {}", v.episode, v.frames, v.replayed);
    }
    if let Some(rrd) = rrd {
        println!("wrote {} (open it with `rerun {}`)", rrd.display(), rrd.display());
    }
    Ok(())
}
