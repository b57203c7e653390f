//! `wdd cache stats|verify|gc`: inspect, check and trim the artifact cache.

use anyhow::Result;
use clap::{Args, Subcommand};
use std::process::ExitCode;
use wdd::cache;

#[derive(Args, Debug)]
pub struct CacheArgs {
    /// Cache: a folder or an object-store URL (s3://bucket/prefix, gs://, az://, file://).
    #[arg(long, global = true, default_value = "cache")]
    pub cache: String,
    /// With an object-store cache: the folder of local copies.
    #[arg(long, global = true, default_value = "cache", value_name = "DIR")]
    pub local_cache: String,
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
        /// Size limit (suffixes K, M, G, T: powers of 1024).
        #[arg(long, value_parser = parse_bytes)]
        max_bytes: u64,
    },
}

fn parse_bytes(s: &str) -> Result<u64, String> {
    let s = s.trim();
    let (num, mult) = match s.chars().last() {
        Some('K' | 'k') => (&s[..s.len() - 1], 1u64 << 10),
        Some('M' | 'm') => (&s[..s.len() - 1], 1 << 20),
        Some('G' | 'g') => (&s[..s.len() - 1], 1 << 30),
        Some('T' | 't') => (&s[..s.len() - 1], 1 << 40),
        _ => (s, 1),
    };
    num.trim()
        .parse::<u64>()
        .map(|n| n.saturating_mul(mult))
        .map_err(|_| format!("not a size: {s:?}"))
}

pub fn run(a: CacheArgs) -> Result<ExitCode> {
    // Opening a folder cache creates it: a misspelt path must not read as an empty cache.
    if !cache::is_url(&a.cache) && !std::path::Path::new(&a.cache).is_dir() {
        anyhow::bail!("{}: no cache there (not a folder)", a.cache);
    }
    let c = super::open_cache(&wdd::config::PipelineParams {
        cache: a.cache.clone(),
        local_cache: a.local_cache.clone(),
        ..Default::default()
    })?;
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
