//! `wdd cache stats|verify|gc|rekey`: inspect, check, trim and re-key the artifact cache.

use anyhow::{Context, Result};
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
    /// Re-hashes every entry (checking MACs with the cache secret, if one is configured);
    /// removes and reports corrupt or rejected ones (exit 1 if any).
    Verify,
    /// Rewrites entries made under another secret (or plain ones) with a MAC under the
    /// configured secret ($WDD_CACHE_SECRET_FILE or cache.secret_file), without recomputing
    /// them. Entries neither secret verifies are listed and left (exit 1 if any).
    Rekey {
        /// File holding the secret the entries were written with.
        #[arg(
            long,
            value_name = "FILE",
            conflicts_with = "from_plain",
            required_unless_present = "from_plain"
        )]
        old_secret_file: Option<std::path::PathBuf>,
        /// Trust the plain (unkeyed) entries there now, and key them: only for a cache no
        /// one else could write to until now.
        #[arg(long)]
        from_plain: bool,
    },
    /// Removes least-recently-used entries until at most --max-bytes remain.
    Gc {
        /// Size limit: bytes, or with a unit (10G or 10GB = 10^10 bytes, 10GiB = 10 x 2^30).
        #[arg(long, value_parser = wdd::budget::parse_size)]
        max_bytes: u64,
    },
}

pub fn run(a: CacheArgs) -> Result<ExitCode> {
    let cfg = match &a.config {
        Some(f) => wdd::config::Config::load(f)?,
        None => wdd::config::Config::default(),
    };
    let mut p = cfg.pipeline.clone();
    super::StoreArgs {
        cache: a.cache.clone(),
        local_cache: a.local_cache.clone(),
    }
    .apply(&mut p);
    // Opening a folder cache creates it: a misspelt path must not read as an empty cache.
    if !cache::is_url(&p.cache) && !std::path::Path::new(&p.cache).is_dir() {
        anyhow::bail!("{}: no cache there (not a folder)", p.cache);
    }
    let c = super::open_cache(&p, &cfg.cache)?;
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
            let r = cache::verify_all(store, c.secret())?;
            for (stage, key, why) in &r.removed {
                outln!("unusable {stage}/{key}: {why} (removed)");
            }
            outln!(
                "{} entries verified{}, {} corrupt removed ({} of them rejected by the secret), \
                 {} stale temporary files removed",
                r.ok,
                match c.secret() {
                    Some(s) => format!(" with secret {}", s.id_hex()),
                    None => String::new(),
                },
                r.removed.len(),
                r.rejected,
                r.temporaries
            );
            if r.keyed_unchecked > 0 {
                outln!(
                    "{} keyed entries not checked: no cache secret (${})",
                    r.keyed_unchecked,
                    cache::secret::ENV
                );
            }
            Ok(ExitCode::from(if r.removed.is_empty() {
                super::exit::OK
            } else {
                super::exit::FAILED_ITEMS
            }))
        }
        CacheCommand::Rekey {
            old_secret_file,
            from_plain: _,
        } => {
            let Some(new) = c.secret() else {
                anyhow::bail!(
                    "no cache secret to key the entries with: set ${} or cache.secret_file",
                    cache::secret::ENV
                );
            };
            let old = match &old_secret_file {
                Some(f) => {
                    Some(cache::Secret::from_file(f).context("reading the old cache secret")?)
                }
                None => None,
            };
            if old.as_ref() == Some(new) {
                anyhow::bail!("the old and the new cache secret are the same");
            }
            let r = cache::rekey(store, new, old.as_ref())?;
            for (stage, key, why) in &r.unverified {
                outln!("not re-keyed {stage}/{key}: {why} (left)");
            }
            outln!(
                "{} entries re-keyed to secret {}, {} already under it, {} verified by neither (left)",
                r.rekeyed,
                new.id_hex(),
                r.current,
                r.unverified.len()
            );
            Ok(ExitCode::from(if r.unverified.is_empty() {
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
