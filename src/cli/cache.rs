//! `wdd cache stats|verify|gc`: inspect, check and trim the artifact cache.

use anyhow::Result;
use clap::{Args, Subcommand};
use std::process::ExitCode;
use wdd::cache;

#[derive(Args, Debug)]
pub struct CacheArgs {
    /// Cache: a folder or an object-store URL (s3://bucket/prefix, gs://, az://, file://);
    /// default: `pipeline.cache` of --config, else `cache`.
    #[arg(long, global = true)]
    pub cache: Option<String>,
    /// With an object-store cache: the folder of local copies (default: `pipeline.local_cache`).
    #[arg(long, global = true, value_name = "DIR")]
    pub local_cache: Option<String>,
    /// Parameter file whose `[pipeline]` names the cache.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<std::path::PathBuf>,
    #[command(subcommand)]
    pub command: CacheCommand,
}

#[derive(Subcommand, Debug)]
pub enum CacheCommand {
    /// Entries and bytes per stage.
    Stats {
        /// One JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Re-hashes every entry; removes and reports corrupt ones (exit 1 if any).
    Verify,
    /// Removes least-recently-used entries until at most --max-bytes remain.
    Gc {
        /// Size limit: bytes, or with a unit (10G or 10GB = 10^10 bytes, 10GiB = 10 x 2^30).
        #[arg(long, value_parser = wdd::budget::parse_size)]
        max_bytes: u64,
    },
}

pub fn run(a: CacheArgs) -> Result<ExitCode> {
    let mut p = match &a.config {
        Some(f) => wdd::config::Config::load(f)?.pipeline,
        None => wdd::config::PipelineParams::default(),
    };
    super::StoreArgs {
        cache: a.cache.clone(),
        local_cache: a.local_cache.clone(),
    }
    .apply(&mut p);
    // Opening a folder cache creates it: a misspelt path must not read as an empty cache.
    if !cache::is_url(&p.cache) && !std::path::Path::new(&p.cache).is_dir() {
        anyhow::bail!("{}: no cache there (not a folder)", p.cache);
    }
    let c = super::open_cache(&p)?;
    let store = c.store();
    match a.command {
        CacheCommand::Stats { json } => {
            let stats = cache::stats(store)?;
            if json {
                let map: serde_json::Map<String, serde_json::Value> = stats
                    .iter()
                    .map(|(s, u)| (s.clone(), serde_json::to_value(u).unwrap()))
                    .collect();
                outln!("{}", serde_json::to_string_pretty(&map)?);
            } else {
                outln!("{:>10} {:>9} {:>14}", "stage", "entries", "bytes");
                let (mut n, mut b) = (0, 0);
                for (s, u) in &stats {
                    outln!("{s:>10} {:>9} {:>14}", u.entries, u.bytes);
                    n += u.entries;
                    b += u.bytes;
                }
                outln!("{:>10} {n:>9} {b:>14}", "total");
            }
            Ok(ExitCode::SUCCESS)
        }
        CacheCommand::Verify => {
            let r = cache::verify_all(store)?;
            for (stage, key, why) in &r.removed {
                outln!("unusable {stage}/{key}: {why} (removed)");
            }
            outln!(
                "{} entries verified, {} corrupt removed, {} stale temporary files removed",
                r.ok,
                r.removed.len(),
                r.temporaries
            );
            Ok(ExitCode::from(if r.removed.is_empty() {
                super::exit::OK
            } else {
                super::exit::FAILED_ITEMS
            }))
        }
        CacheCommand::Gc { max_bytes } => {
            let (n, freed) = cache::gc(store, max_bytes)?;
            outln!("removed {n} entries, freed {freed} bytes");
            Ok(ExitCode::SUCCESS)
        }
    }
}
