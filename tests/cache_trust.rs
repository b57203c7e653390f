//! A shared cache nobody can poison, driven through the binary: an entry planted by anyone
//! who can write to the cache (another mesh's curve under this key, well-formed and correctly
//! hashed) is served without a secret and rejected with one; a planted keyed entry made with
//! another secret is rejected; the rerun's curves equal a clean run's bit for bit, each
//! rejection is counted, and the bad entry is replaced. Readers without the secret neither read
//! nor remove keyed entries; `wdd cache rekey` moves a cache to a new secret without
//! recomputing; a named secret that cannot be used stops the run (exit 2) and the secret
//! never appears in what wdd prints or stores. The same planted entry in an S3 bucket.

mod common;
#[path = "common/s3.rs"]
mod s3;

use common::runs::{collection, curves, ingest_env, Run};
use std::path::{Path, PathBuf};
use wdd::cache::{Cache, Key, Secret};
use wdd::curve::Curve;

const SECRET: &str = "team secret 7f3a9c0e5b21d84a6e0f";
const OTHER: &str = "someone else's secret 0a1b2c3d4e5f";

/// A secret file with the owner-only mode a deploy would give it.
fn secret_file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    p
}

fn secret(text: &str) -> Secret {
    Secret::from_bytes(text.as_bytes()).unwrap()
}

fn run(input: &Path, cache: &Path, out: &Path, secret: Option<&Path>) -> Run {
    let env: Vec<(&str, &std::ffi::OsStr)> = secret
        .map(|s| ("WDD_CACHE_SECRET_FILE", s.as_os_str()))
        .into_iter()
        .collect();
    let r = ingest_env(input, cache, out, &[], &env);
    assert!(r.ok, "{}", r.stderr);
    r
}

fn key(record: &serde_json::Value, field: &str) -> Key {
    Key::from_hex(record[field].as_str().unwrap()).unwrap()
}

fn entry_path(cache: &Path, stage: &str, key: &Key) -> PathBuf {
    let hex = key.hex();
    cache.join(stage).join(&hex[..2]).join(format!("{hex}.wdd"))
}

/// Writes `curve` under `key` in `cache`, over whatever is there, hashed plain or keyed.
fn plant(cache: &Path, key: &Key, curve: &Curve, secret: Option<Secret>) {
    let _ = std::fs::remove_file(entry_path(cache, "curve", key));
    Cache::open(cache)
        .with_secret(secret)
        .put(key, curve)
        .unwrap();
}

fn by_path(records: &[serde_json::Value], path: &str) -> usize {
    records.iter().position(|r| r["path"] == path).unwrap()
}

fn rejected(r: &Run) -> u64 {
    r.summary["cache_rejected"].as_u64().unwrap()
}

fn computed(r: &Run, stage: &str) -> u64 {
    r.summary["stages"][stage]["computed"].as_u64().unwrap()
}

#[test]
fn planted_entries_are_served_without_a_secret_and_rejected_with_one() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let team = secret_file(dir.path(), "team.secret", SECRET);
    let (plain, keyed) = (dir.path().join("plain"), dir.path().join("keyed"));
    let out = |n: &str| dir.path().join(format!("{n}.jsonl"));

    let clean = run(&input, &plain, &out("clean"), None);
    let clean_keyed = run(&input, &keyed, &out("clean-keyed"), Some(&team));
    assert_eq!(
        curves(&clean_keyed),
        curves(&clean),
        "a secret changes no result"
    );
    assert_eq!(rejected(&clean_keyed), 0);
    // The victim (torus_a) and the curve planted under its key (torus_b's).
    let (v, d) = (
        by_path(&clean.records, "torus_a.off"),
        by_path(&clean.records, "torus_b.off"),
    );
    let (victim, donor) = (&clean.records[v], &clean.records[d]);
    assert_ne!(victim["F"], donor["F"]);
    let target = key(victim, "curve_key");
    let forged: Curve = Cache::open(&plain).get(&key(donor, "curve_key")).unwrap();

    // Without a secret a well-formed planted entry is served: what keys are for.
    plant(&plain, &target, &forged, None);
    let fooled = run(&input, &plain, &out("fooled"), None);
    assert_eq!(
        fooled.records[v]["F"], donor["F"],
        "served the planted curve"
    );

    // With the secret: the same planted plain entry, then one keyed with another secret.
    for (attack, by) in [("plain", None), ("other secret", Some(secret(OTHER)))] {
        plant(&keyed, &target, &forged, by);
        let r = run(&input, &keyed, &out("attacked"), Some(&team));
        assert_eq!(
            curves(&r),
            curves(&clean),
            "{attack}: 0 wrong curves served"
        );
        assert_eq!(rejected(&r), 1, "{attack}: the rejection is counted");
        assert_eq!(computed(&r, "curve"), 1, "{attack}: and recomputed");
        assert!(
            r.stderr.contains("1 cache entries rejected"),
            "{attack}: {}",
            r.stderr
        );
        // Replaced: the next run reads it.
        let again = run(&input, &keyed, &out("again"), Some(&team));
        assert_eq!(
            (rejected(&again), computed(&again, "curve")),
            (0, 0),
            "{attack}"
        );
        assert_eq!(curves(&again), curves(&clean));
    }

    // A whole plain cache read with the secret (a bucket written before keys, or by
    // anyone): every entry it reads is rejected, the curves are the clean ones, and what it
    // leaves is keyed.
    let r = run(&input, &plain, &out("migrated"), Some(&team));
    assert_eq!(curves(&r), curves(&clean));
    assert!(rejected(&r) >= 5, "{}", r.summary);
    let v = common::TestCommand::new(["cache", "verify", "--cache", plain.to_str().unwrap()])
        .env("WDD_CACHE_SECRET_FILE", &team)
        .expect(0);
    assert!(v.stdout.contains(" 0 corrupt removed"), "{}", v.stdout);
    let r = run(&input, &plain, &out("migrated-again"), Some(&team));
    assert_eq!((rejected(&r), computed(&r, "curve")), (0, 0));
}

#[test]
fn readers_without_the_secret_leave_keyed_entries_alone() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let team = secret_file(dir.path(), "team.secret", SECRET);
    let cache = dir.path().join("cache");
    let out = |n: &str| dir.path().join(format!("{n}.jsonl"));
    let keyed = run(&input, &cache, &out("keyed"), Some(&team));
    let unkeyed = run(&input, &cache, &out("unkeyed"), None);
    assert_eq!(curves(&unkeyed), curves(&keyed));
    assert!(unkeyed.summary["cache_keyed_unread"].as_u64().unwrap() >= 5);
    assert_eq!(rejected(&unkeyed), 0);
    let v =
        common::TestCommand::new(["cache", "verify", "--cache", cache.to_str().unwrap()]).expect(0);
    assert!(
        v.stdout.contains("keyed entries not checked"),
        "{}",
        v.stdout
    );
    assert!(v.stdout.contains(" 0 corrupt removed"), "{}", v.stdout);
    // Nothing it did cost the keyed cache an entry.
    let warm = run(&input, &cache, &out("warm"), Some(&team));
    // Every stage (the source index has no row of its own in the summary).
    for stage in &wdd::cache::STAGES[1..] {
        assert_eq!(computed(&warm, stage), 0, "{stage}");
    }
    assert_eq!(rejected(&warm), 0);
}

#[test]
fn rekey_moves_a_cache_to_a_new_secret_without_recomputing() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let old = secret_file(dir.path(), "old.secret", OTHER);
    let new = secret_file(dir.path(), "new.secret", SECRET);
    let (cache, plain) = (dir.path().join("cache"), dir.path().join("plain"));
    let out = |n: &str| dir.path().join(format!("{n}.jsonl"));
    let first = run(&input, &cache, &out("old"), Some(&old));
    run(&input, &plain, &out("plain"), None);
    let rekey = |c: &Path, from: &[&str]| {
        common::TestCommand::new(["cache", "rekey", "--cache", c.to_str().unwrap()])
            .args(from)
            .env("WDD_CACHE_SECRET_FILE", &new)
    };
    // A mistyped old secret re-keys nothing and removes nothing.
    let wrong = rekey(&cache, &["--old-secret-file", new.to_str().unwrap()]).expect(2);
    assert!(wrong.stderr.contains("the same"), "{}", wrong.stderr);
    let none = rekey(&cache, &["--from-plain"]).expect(1);
    assert!(
        none.stdout.contains("0 entries re-keyed"),
        "{}",
        none.stdout
    );
    let moved = rekey(&cache, &["--old-secret-file", old.to_str().unwrap()]).ok();
    assert!(moved.contains("verified by neither"), "{moved}");
    rekey(&plain, &["--from-plain"]).ok();
    for c in [&cache, &plain] {
        let r = run(&input, c, &out("new"), Some(&new));
        assert_eq!(curves(&r), curves(&first));
        assert_eq!(
            (rejected(&r), computed(&r, "eigen"), computed(&r, "curve")),
            (0, 0, 0)
        );
    }
    // The old secret is out.
    let r = run(&input, &cache, &out("old-again"), Some(&old));
    assert!(rejected(&r) >= 5);
    // Re-keying needs a secret to key with.
    let bare = common::TestCommand::new(["cache", "rekey", "--from-plain", "--cache"])
        .args([cache.to_str().unwrap()])
        .expect(2);
    assert!(bare.stderr.contains("no cache secret"), "{}", bare.stderr);
}

#[test]
fn an_unusable_secret_file_stops_the_run_and_the_secret_is_never_shown() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let cache = dir.path().join("cache");
    let empty = secret_file(dir.path(), "empty.secret", "\n");
    let short = secret_file(dir.path(), "short.secret", "hunter2");
    let missing = dir.path().join("missing.secret");
    let exposed = secret_file(dir.path(), "exposed.secret", SECRET);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&exposed, std::fs::Permissions::from_mode(0o644)).unwrap();
    }
    let ingest = |env: Option<&Path>, config: Option<&Path>| {
        let mut c = common::TestCommand::new(["ingest", input.to_str().unwrap(), "--cache"])
            .args([cache.to_str().unwrap()]);
        if let Some(f) = config {
            c = c.args(["--config", f.to_str().unwrap()]);
        }
        if let Some(e) = env {
            c = c.env("WDD_CACHE_SECRET_FILE", e);
        }
        c
    };
    for (file, says) in [
        (&empty, "is empty"),
        (&short, "holds 7 bytes"),
        (&missing, "missing.secret"),
        (&exposed, "mode 644"),
    ] {
        let r = ingest(Some(file), None).expect(2);
        assert!(r.stderr.contains(says), "{}", r.stderr);
        assert!(!r.stderr.contains("hunter2"), "{}", r.stderr);
        assert!(!r.stderr.contains(SECRET), "{}", r.stderr);
        assert!(r.stdout.is_empty(), "nothing ran: {}", r.stdout);
        // The same from the parameter file.
        let toml = dir.path().join("p.toml");
        std::fs::write(
            &toml,
            format!("[cache]\nsecret_file = {:?}\n", file.to_str().unwrap()),
        )
        .unwrap();
        let r = ingest(None, Some(&toml)).expect(2);
        assert!(r.stderr.contains(says), "{}", r.stderr);
    }
    assert!(!cache.exists(), "no fallback to plain entries");

    // A good secret, with every log line on: not in any output, record, summary or entry.
    let team = secret_file(dir.path(), "team.secret", SECRET);
    let out = dir.path().join("records.jsonl");
    let summary = dir.path().join("summary.json");
    let r = ingest(Some(&team), None)
        .args(["--out", out.to_str().unwrap(), "--summary"])
        .args([summary.to_str().unwrap()])
        .env("WDD_LOG", "trace")
        .expect(0);
    let mut seen = vec![r.stdout, r.stderr];
    for f in [&out, &summary] {
        seen.push(std::fs::read_to_string(f).unwrap());
    }
    assert!(seen[1].contains("secret id"), "the debug log names the id");
    for text in &seen {
        assert!(!text.contains(SECRET), "the secret leaked: {text}");
    }
    let mut stack = vec![cache.clone()];
    let mut entries = 0;
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            if e.path().is_dir() {
                stack.push(e.path());
            } else {
                let bytes = std::fs::read(e.path()).unwrap();
                assert!(
                    !bytes.windows(SECRET.len()).any(|w| w == SECRET.as_bytes()),
                    "{}",
                    e.path().display()
                );
                entries += 1;
            }
        }
    }
    assert!(entries > 10);
    // No command takes the secret itself: only files name it.
    let help = common::TestCommand::new(["cache", "rekey", "--help"]).ok();
    assert!(help.contains("--old-secret-file <FILE>"), "{help}");
}

#[test]
fn a_planted_object_in_a_bucket_is_rejected_and_replaced() {
    let server = s3::S3Server::start(&["wdd"]);
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let team = secret_file(dir.path(), "team.secret", SECRET);
    let out = |n: &str| dir.path().join(format!("{n}.jsonl"));
    let ingest = |name: &str, local: &str| {
        let records = out(name);
        let summary = dir.path().join(format!("{name}.summary.json"));
        let local = dir.path().join(local);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_wdd"))
            .args([
                "ingest",
                input.to_str().unwrap(),
                "--cache",
                "s3://wdd/team",
            ])
            .args(["--local-cache", local.to_str().unwrap()])
            .args(["--out", records.to_str().unwrap()])
            .args(["--summary", summary.to_str().unwrap()])
            .envs(server.env())
            .env("WDD_CACHE_SECRET_FILE", &team)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(0), "{text}");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
        let recs: Vec<serde_json::Value> = std::fs::read_to_string(&records)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        (recs, s)
    };
    let (clean, _) = ingest("clean", "local1");
    let (victim, donor) = (
        key(&clean[by_path(&clean, "torus_a.off")], "curve_key"),
        key(&clean[by_path(&clean, "torus_b.off")], "curve_key"),
    );
    // A bucket writer without the secret overwrites the victim's object with a well-formed
    // plain entry of the donor's curve (behind the server, as any PUT could).
    let scratch = dir.path().join("scratch");
    let forged: Curve = Cache::open(dir.path().join("local1"))
        .with_secret(Some(secret(SECRET)))
        .get(&donor)
        .unwrap();
    Cache::open(&scratch).put(&victim, &forged).unwrap();
    let object = server
        .objects("wdd/team/curve")
        .into_iter()
        .find(|p| p.file_name().unwrap() == format!("{}.wdd", victim.hex()).as_str())
        .expect("the victim's curve is an object in the bucket");
    let planted = std::fs::read(entry_path(&scratch, "curve", &victim)).unwrap();
    std::fs::write(&object, &planted).unwrap();
    // A fresh machine (no local copy) reads the bucket: rejected, recomputed, replaced.
    let (r, s) = ingest("attacked", "local2");
    assert_eq!(curves_of(&r), curves_of(&clean), "0 wrong curves served");
    assert_eq!(s["cache_rejected"], 1, "{s}");
    assert_ne!(
        std::fs::read(&object).unwrap(),
        planted,
        "replaced in the bucket"
    );
    let (r, s) = ingest("after", "local3");
    assert_eq!(curves_of(&r), curves_of(&clean));
    assert_eq!(
        (
            s["cache_rejected"].as_u64(),
            s["stages"]["curve"]["computed"].as_u64()
        ),
        (Some(0), Some(0))
    );
}

fn curves_of(r: &[serde_json::Value]) -> Vec<(String, serde_json::Value, serde_json::Value)> {
    common::runs::curves_of(r)
}

#[test]
fn run_records_are_sealed_and_collect_refuses_a_forged_shard() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let team = secret_file(dir.path(), "team.secret", SECRET);
    let cache = dir.path().join("cache");
    let c = cache.to_str().unwrap();
    let shard = |i: u32| {
        common::TestCommand::new(["ingest", input.to_str().unwrap(), "--cache", c])
            .args([
                "--run",
                "nightly",
                "--shard",
                &format!("{i}/2"),
                "--out",
                "-",
            ])
            .env("WDD_CACHE_SECRET_FILE", &team)
            .expect(0)
    };
    let collect = |out: &Path, secret: bool| {
        let mut cmd = common::TestCommand::new(["collect", "nightly", "--cache", c, "--out"])
            .args([out.to_str().unwrap()]);
        if secret {
            cmd = cmd.env("WDD_CACHE_SECRET_FILE", &team);
        }
        cmd.run()
    };
    shard(0);
    shard(1);
    let clean = run(
        &input,
        &dir.path().join("plain"),
        &dir.path().join("p.jsonl"),
        None,
    );
    let merged = dir.path().join("merged.jsonl");
    let r = collect(&merged, true);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    let read = |p: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(p)
            .unwrap_or_default()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    };
    assert_eq!(curves_of(&read(&merged)), curves(&clean));
    // Without the secret the sealed records are not read.
    let r = collect(&dir.path().join("unkeyed.jsonl"), false);
    assert_ne!(r.code, Some(0));
    assert!(r.stderr.contains("needs the cache secret"), "{}", r.stderr);

    // A bucket writer swaps one record's curve for another's, as a plain object.
    let object = cache.join("runs/nightly/ingest/2/0.records.jsonl");
    let sealed = std::fs::read_to_string(&object).unwrap();
    let (body, trailer) = sealed.rsplit_once("\n#wdd-mac:v1:").unwrap();
    assert_eq!(trailer.len(), 8 + 1 + 64 + 1);
    let mut lines: Vec<serde_json::Value> = body
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(lines.len() >= 2);
    lines[0]["F"] = lines[1]["F"].clone();
    let forged: String = lines.iter().map(|l| format!("{l}\n")).collect();
    std::fs::write(&object, forged).unwrap();
    let attacked = dir.path().join("attacked.jsonl");
    let r = collect(&attacked, true);
    assert_ne!(r.code, Some(0), "a forged shard is not merged");
    assert!(r.stderr.contains("not keyed"), "{}", r.stderr);
    let served = read(&attacked);
    let truth = curves(&clean);
    for (path, _, f) in curves_of(&served) {
        let want = truth.iter().find(|t| t.0 == path).unwrap();
        assert_eq!(&f, &want.2, "{path}: a wrong curve was served");
    }
    // Rerunning the shard rewrites its records (from the cache): merged again.
    shard(0);
    let r = collect(&merged, true);
    assert_eq!(r.code, Some(0), "{}", r.stderr);
    assert_eq!(curves_of(&read(&merged)), curves(&clean));
}
