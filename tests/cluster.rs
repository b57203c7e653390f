//! Sharded runs against a real S3 server on loopback (s3s-fs, in-process; see
//! `common/s3.rs`): ingest with the cache in a bucket, warm reruns from a fresh machine,
//! verification, damaged objects detected; three concurrent shard processes, one killed and
//! restarted, merged by `wdd collect` into exactly the curves of one process; shards racing on
//! one key; scheduler variables; matrix rows by shard.

mod common;
#[path = "common/s3.rs"]
mod s3;

use common::runs::{collection, curves_of as curves};
use s3::S3Server;
use serde_json::Value;
use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use wdd::mesh::{synth, write};

fn wdd_env(server: &S3Server, args: &[&str], env: &[(&str, &str)]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wdd"))
        .args(args)
        .envs(server.env())
        .envs(env.iter().copied())
        .output()
        .expect("run wdd")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn records(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn summary(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn computed(s: &Value, stage: &str) -> u64 {
    s["stages"][stage]["computed"].as_u64().unwrap()
}

#[test]
fn a_bucket_cache_serves_a_fresh_machine_and_damaged_objects_are_detected() {
    let server = S3Server::start(&["wdd"]);
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let url = "s3://wdd/nightly";
    let local = |n: &str| dir.path().join(n).display().to_string();
    let ingest = |name: &str, local_dir: &str, extra: &[&str]| {
        let out = dir.path().join(format!("{name}.jsonl"));
        let sum = dir.path().join(format!("{name}.summary.json"));
        let mut args = vec![
            "ingest",
            input.to_str().unwrap(),
            "--cache",
            url,
            "--local-cache",
            local_dir,
            "--out",
            out.to_str().unwrap(),
            "--summary",
            sum.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = wdd_env(&server, &args, &[]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", text(&o));
        (records(&out), summary(&sum), text(&o))
    };
    let (cold, s, _) = ingest("cold", &local("local1"), &[]);
    assert_eq!(s["ok"], 6);
    assert_eq!(
        computed(&s, "eigen"),
        5,
        "the two sphere copies share one eigenbasis"
    );
    let eigen_objects: Vec<_> = server
        .objects("wdd/nightly/eigen")
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "wdd"))
        .collect();
    assert_eq!(eigen_objects.len(), 5, "entries are objects in the bucket");

    // Another machine (empty local folder): everything comes from the bucket.
    let (warm, s, _) = ingest("warm", &local("local2"), &[]);
    // Every stage (the source index has no row of its own in the summary).
    for stage in &wdd::cache::STAGES[1..] {
        assert_eq!(
            computed(&s, stage),
            0,
            "{stage} recomputed on a warm bucket"
        );
    }
    assert_eq!(curves(&warm), curves(&cold));

    let verify = |local_dir: &str| {
        wdd_env(
            &server,
            &[
                "cache",
                "verify",
                "--cache",
                url,
                "--local-cache",
                local_dir,
            ],
            &[],
        )
    };
    let v = verify(&local("local3"));
    assert_eq!(v.status.code(), Some(0), "{}", text(&v));
    assert!(text(&v).contains(" 0 corrupt removed"), "{}", text(&v));

    // Damage one eigenbasis in the bucket (behind the server's back); a run that needs it
    // (a filter the default records' parts do not hold: new embeddings from the cached
    // eigenbases) detects it and recomputes it.
    let mut bytes = std::fs::read(&eigen_objects[0]).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(&eigen_objects[0], &bytes).unwrap();
    let (commute, s, log) = ingest("commute", &local("local4"), &["--filter", "commute"]);
    assert_eq!(
        computed(&s, "eigen"),
        1,
        "only the damaged eigenbasis: {log}"
    );
    assert!(log.contains("unusable cache entry removed"), "{log}");
    assert_eq!(commute.len(), 6);
    // The replacement is whole and the commute curves match a local-cache run.
    let local_run = dir.path().join("commute-local.jsonl");
    let o = wdd_env(
        &server,
        &[
            "ingest",
            input.to_str().unwrap(),
            "--cache",
            &local("plain"),
            "--filter",
            "commute",
            "--out",
            local_run.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(curves(&commute), curves(&records(&local_run)));

    // `cache verify` names a damaged object and removes it.
    let curve_objects = server.objects("wdd/nightly/curve");
    let victim = curve_objects
        .iter()
        .find(|p| p.extension().is_some_and(|e| e == "wdd"))
        .unwrap();
    let mut bytes = std::fs::read(victim).unwrap();
    bytes[100] ^= 1;
    std::fs::write(victim, &bytes).unwrap();
    let v = verify(&local("local5"));
    assert_eq!(v.status.code(), Some(1), "{}", text(&v));
    let stem = victim.file_stem().unwrap().to_string_lossy().into_owned();
    assert!(
        text(&v).contains(&format!("unusable curve/{stem}")),
        "{}",
        text(&v)
    );
    let v = verify(&local("local6"));
    assert_eq!(
        v.status.code(),
        Some(0),
        "removed, so clean now: {}",
        text(&v)
    );
}

/// Twelve meshes of 4.6k vertices, four per shard of three (chosen by the assignment
/// itself): large enough that a shard killed after its first mesh has work left.
fn sharded_collection(dir: &Path) -> std::path::PathBuf {
    let root = dir.join("meshes");
    std::fs::create_dir_all(&root).unwrap();
    let mut per = [0; 3];
    let mut made = 0;
    for i in 0..200u64 {
        let name = format!("shape{i:03}.off");
        let s = wdd::shard::shard_of(&name, 3) as usize;
        if per[s] == 4 {
            continue;
        }
        per[s] += 1;
        let m = synth::jitter(&synth::torus(2.0, 0.5 + 0.02 * i as f64, 96, 48), 0.01, i);
        write::save(&m, &root.join(&name)).unwrap();
        made += 1;
        if made == 12 {
            break;
        }
    }
    root
}

#[test]
fn three_shards_one_killed_and_restarted_collect_to_the_single_process_curves() {
    let server = S3Server::start(&["wdd"]);
    let dir = tempfile::tempdir().unwrap();
    let input = sharded_collection(dir.path());
    let url = "s3://wdd/cluster";
    let spawn = |index: usize| {
        let local = dir.path().join(format!("local{index}"));
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_wdd"));
        cmd.args([
            "ingest",
            input.to_str().unwrap(),
            "--run",
            "nightly",
            "--cache",
            url,
            "--local-cache",
            local.to_str().unwrap(),
        ])
        .envs(server.env())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
        // Each shard learns its index the way its scheduler tells it.
        match index {
            0 => {
                cmd.args(["--shard", "0/3"]);
            }
            1 => {
                cmd.env("JOB_COMPLETION_INDEX", "1").env("WDD_SHARDS", "3");
            }
            _ => {
                cmd.envs([
                    ("SLURM_ARRAY_TASK_ID", "3"),
                    ("SLURM_ARRAY_TASK_MIN", "1"),
                    ("SLURM_ARRAY_TASK_COUNT", "3"),
                ]);
            }
        }
        cmd.spawn().unwrap()
    };
    let mut shards: Vec<_> = (0..3).map(spawn).collect();
    // Kill shard 1 once its first mesh is done.
    {
        let err = shards[1].stderr.take().unwrap();
        let mut lines = std::io::BufReader::new(err).lines();
        let first = lines
            .by_ref()
            .map_while(Result::ok)
            .find(|l| l.starts_with("[1/"));
        assert!(first.is_some(), "shard 1 reported no mesh");
        shards[1].kill().unwrap();
        shards[1].wait().unwrap();
    }
    for i in [0, 2] {
        let o = shards
            .remove(if i == 0 { 0 } else { 1 })
            .wait_with_output()
            .unwrap();
        assert_eq!(o.status.code(), Some(0), "shard {i}: {}", text(&o));
    }
    let merged = dir.path().join("merged.jsonl");
    let collect = |extra: &[&str]| {
        let mut args = vec![
            "collect",
            "nightly",
            "--cache",
            url,
            "--local-cache",
            dir.path().join("collector").to_str().unwrap(),
            "--out",
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        args.push(merged.display().to_string());
        args.extend(extra.iter().map(|s| s.to_string()));
        let refs: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        wdd_env(&server, &refs, &[])
    };
    let c = collect(&[]);
    assert_eq!(
        c.status.code(),
        Some(1),
        "shard 1 is unfinished: {}",
        text(&c)
    );
    assert!(
        text(&c).contains("unfinished: shard 1/3: 4 meshes missing"),
        "{}",
        text(&c)
    );
    assert_eq!(records(&merged).len(), 8);

    // Restart shard 1: it finishes, reusing what it had stored before it was killed.
    let o = spawn(1).wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let log = text(&o);
    assert!(
        log.contains("(cached)"),
        "the restart reused its stored work: {log}"
    );
    let sum = dir.path().join("collect.json");
    let c = collect(&["--summary", sum.to_str().unwrap()]);
    assert_eq!(c.status.code(), Some(0), "{}", text(&c));
    let s = summary(&sum);
    assert_eq!(s["records"], 12);
    assert_eq!(s["listed"], 12);
    // `--out -`: the same records on stdout.
    let collector = dir.path().join("collector");
    let o = wdd_env(
        &server,
        &[
            "collect",
            "nightly",
            "--cache",
            url,
            "--local-cache",
            collector.to_str().unwrap(),
            "--out",
            "-",
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(
        String::from_utf8_lossy(&o.stdout),
        std::fs::read_to_string(&merged).unwrap()
    );

    // One process, local cache: the same curves, in the same order.
    let single = dir.path().join("single.jsonl");
    let o = wdd_env(
        &server,
        &[
            "ingest",
            input.to_str().unwrap(),
            "--cache",
            dir.path().join("single-cache").to_str().unwrap(),
            "--out",
            single.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(curves(&records(&merged)), curves(&records(&single)));

    // Retrying a finished shard changes nothing.
    let o = spawn(2).wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(collect(&[]).status.code(), Some(0));
    assert_eq!(curves(&records(&merged)), curves(&records(&single)));

    // Matrix rows by shard, assembled by collect: the one-process matrix, bit for bit.
    for i in 0..4 {
        let shard = format!("{i}/4");
        let o = wdd_env(
            &server,
            &[
                "matrix",
                "--run",
                "nightly",
                "--shard",
                &shard,
                "--cache",
                url,
                "--local-cache",
                dir.path().join("m").to_str().unwrap(),
            ],
            &[],
        );
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    }
    let assembled = dir.path().join("assembled.npy");
    let c = collect(&["--matrix", assembled.to_str().unwrap()]);
    assert_eq!(c.status.code(), Some(0), "{}", text(&c));
    let whole = dir.path().join("whole.npy");
    let o = wdd_env(
        &server,
        &[
            "matrix",
            single.to_str().unwrap(),
            // Shard rows compare the records' curves (a combination needs the whole
            // collection's medians), so the single-process matrix here does too.
            "--descriptor",
            "curve",
            "--out",
            whole.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(
        std::fs::read(&assembled).unwrap(),
        std::fs::read(&whole).unwrap()
    );
    assert_eq!(
        std::fs::read(assembled.with_extension("paths.txt")).unwrap(),
        std::fs::read(whole.with_extension("paths.txt")).unwrap()
    );
}

#[test]
fn shards_racing_on_one_key_both_succeed_and_the_entry_is_whole() {
    use object_store::aws::AmazonS3Builder;
    use std::sync::Arc;
    use wdd::cache::{Key, RemoteStore, Store};
    let server = S3Server::start(&["race"]);
    let dir = tempfile::tempdir().unwrap();
    // In-process: eight clients (own connections, own local folders) put one key at once.
    let stores: Vec<RemoteStore> = (0..8)
        .map(|i| {
            let s3 = AmazonS3Builder::new()
                .with_endpoint(&server.endpoint)
                .with_allow_http(true)
                .with_bucket_name("race")
                .with_region("us-east-1")
                .with_access_key_id(s3::ACCESS_KEY)
                .with_secret_access_key(s3::SECRET_KEY)
                .build()
                .unwrap();
            RemoteStore::with_store(
                Arc::new(s3),
                "p".into(),
                "s3://race/p",
                dir.path().join(format!("l{i}")),
            )
            .unwrap()
        })
        .collect();
    let key = Key([5; 32]);
    let payloads: Vec<Vec<u8>> = (0..8u8).map(|i| vec![i; 300_000]).collect();
    let results: Vec<std::io::Result<bool>> = std::thread::scope(|sc| {
        let hs: Vec<_> = stores
            .iter()
            .zip(&payloads)
            .map(|(s, p)| sc.spawn(move || s.put_if_absent("eigen", &key, &[p])))
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for r in &results {
        assert!(r.is_ok(), "{r:?}");
    }
    assert!(results.iter().any(|r| *r.as_ref().unwrap()));
    let fresh = &stores[0];
    let got = fresh.get_origin("eigen", &key).unwrap().unwrap();
    assert_eq!(got.len(), 300_000);
    assert!(
        got.iter().all(|b| *b == got[0]),
        "one writer's bytes, whole"
    );
    // A later put of the key is a no-op success, and leaves the entry as it was.
    assert!(!stores[3].put_if_absent("eigen", &key, &[b"late"]).unwrap());
    assert_eq!(
        fresh.get_origin("eigen", &key).unwrap().unwrap().len(),
        300_000
    );

    // Two shard processes whose meshes are copies of one shape race on every key of it.
    let input = dir.path().join("meshes");
    std::fs::create_dir_all(&input).unwrap();
    let m = synth::jitter(&synth::torus(2.0, 0.6, 60, 30), 0.01, 9);
    let (mut a, mut b) = (None, None);
    for i in 0.. {
        let name = format!("copy{i}.off");
        match wdd::shard::shard_of(&name, 2) {
            0 if a.is_none() => a = Some(name),
            1 if b.is_none() => b = Some(name),
            _ => {}
        }
        if a.is_some() && b.is_some() {
            break;
        }
    }
    for name in [a.unwrap(), b.unwrap()] {
        write::save(&m, &input.join(name)).unwrap();
    }
    let url = "s3://race/run";
    let kids: Vec<_> = (0..2)
        .map(|i| {
            Command::new(env!("CARGO_BIN_EXE_wdd"))
                .args([
                    "ingest",
                    input.to_str().unwrap(),
                    "--run",
                    "r",
                    "--shard",
                    &format!("{i}/2"),
                    "--cache",
                    url,
                    "--local-cache",
                    dir.path().join(format!("k{i}")).to_str().unwrap(),
                ])
                .envs(server.env())
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for k in kids {
        let o = k.wait_with_output().unwrap();
        assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    }
    let out = dir.path().join("both.jsonl");
    let o = wdd_env(
        &server,
        &[
            "collect",
            "r",
            "--cache",
            url,
            "--local-cache",
            dir.path().join("c").to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let rs = records(&out);
    assert_eq!(rs.len(), 2);
    assert_eq!(rs[0]["F"], rs[1]["F"]);
    let v = wdd_env(
        &server,
        &[
            "cache",
            "verify",
            "--cache",
            url,
            "--local-cache",
            dir.path().join("v").to_str().unwrap(),
        ],
        &[],
    );
    assert!(
        v.status.code() == Some(0) && text(&v).contains(" 0 corrupt removed"),
        "{}",
        text(&v)
    );
}

#[test]
fn bad_cache_urls_and_shards_are_clear_errors() {
    let server = S3Server::start(&["wdd"]);
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let i = input.to_str().unwrap();
    for (args, env, says) in [
        (vec!["--cache", "ftp://x/y"], vec![], "not a cache location"),
        (
            vec!["--cache", "s3://wdd/p"],
            vec![("AWS_ENDPOINT", "http://127.0.0.1:9")],
            "cannot use the cache s3://wdd/p: ",
        ),
        (vec!["--run", "a/b"], vec![], "not a run name"),
        (vec!["--shard", "3/3"], vec![], "not a shard"),
        (
            vec!["--run", "r"],
            vec![("JOB_COMPLETION_INDEX", "1")],
            "--shards N",
        ),
        (vec!["--shards", "4"], vec![], "no index"),
        (
            vec!["--run", "r", "--cache", "s3://wdd/p"],
            vec![("AWS_SECRET_ACCESS_KEY", "wrong")],
            "SignatureDoesNotMatch",
        ),
    ] {
        let mut a = vec!["ingest", i];
        a.extend(args.iter().copied());
        let o = wdd_env(&server, &a, &env);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        assert!(text(&o).contains(says), "{args:?}: {}", text(&o));
    }
}

/// The container arguments (with `$(VAR)` references expanded), `completions` and literal
/// environment of a manifest in deploy/k8s (the simple block-list form those files use).
fn manifest_args(
    path: &Path,
) -> (
    Vec<String>,
    Option<u32>,
    std::collections::HashMap<String, String>,
) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut args = Vec::new();
    let mut env = std::collections::HashMap::new();
    let mut completions = None;
    let (mut in_args, mut name) = (false, None::<String>);
    for line in text.lines() {
        let t = line.trim();
        if let Some(n) = t.strip_prefix("completions:") {
            completions = n.split('#').next().unwrap().trim().parse().ok();
        }
        if t == "args:" {
            in_args = true;
            continue;
        }
        if in_args {
            match t.strip_prefix("- ") {
                Some(a) => args.push(a.trim_matches('"').to_string()),
                None => in_args = false,
            }
        }
        if let Some(n) = t.strip_prefix("- name: ") {
            name = Some(n.split('#').next().unwrap().trim().to_string());
        } else if let (Some(v), Some(n)) = (t.strip_prefix("value: "), name.take()) {
            env.insert(n, v.split('#').next().unwrap().trim().to_string());
        }
    }
    let args = args
        .into_iter()
        .map(
            |a| match a.strip_prefix("$(").and_then(|r| r.strip_suffix(')')) {
                Some(var) => env[var].clone(),
                None => a,
            },
        )
        .collect();
    (args, completions, env)
}

#[test]
fn the_kubernetes_manifests_run_as_written() {
    let server = S3Server::start(&["my-bucket"]);
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    // The pod's paths, mapped onto this machine; everything else exactly as in the manifest.
    let local = |a: String| match a.as_str() {
        "/data/meshes" => input.display().to_string(),
        "/scratch/wdd" => dir.path().join("scratch").display().to_string(),
        "/etc/wdd/pipeline.toml" => repo.join("pipeline.toml").display().to_string(),
        p if p.starts_with("/results/") => dir.path().join(&p[1..]).display().to_string(),
        _ => a,
    };
    std::fs::create_dir_all(dir.path().join("results")).unwrap();
    let secret = dir.path().join("cache.secret");
    std::fs::write(&secret, "a cache secret for the manifests\n").unwrap();
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&secret, std::fs::Permissions::from_mode(0o400)).unwrap();
    }
    // The Secret volume, mounted where the manifests say.
    let local = |a: String| match a.as_str() {
        "/etc/wdd-secret/cache.secret" => secret.display().to_string(),
        _ => local(a),
    };
    let (job, completions, job_env) = manifest_args(&repo.join("deploy/k8s/job.yaml"));
    let secret_env = |env: &std::collections::HashMap<String, String>| {
        local(env["WDD_CACHE_SECRET_FILE"].clone())
    };
    let job_secret = secret_env(&job_env);
    let job: Vec<String> = job.into_iter().map(local).collect();
    let n = completions.expect("completions");
    let shards_flag = job.iter().position(|a| a == "--shards").unwrap();
    assert_eq!(
        job[shards_flag + 1],
        n.to_string(),
        "--shards = completions"
    );
    for index in 0..n {
        let refs: Vec<&str> = job.iter().map(|s| s.as_str()).collect();
        let o = wdd_env(
            &server,
            &refs,
            &[
                ("JOB_COMPLETION_INDEX", &index.to_string()),
                ("WDD_CACHE_SECRET_FILE", &job_secret),
            ],
        );
        assert_eq!(o.status.code(), Some(0), "pod {index}: {}", text(&o));
    }
    let (collect, _, collect_env) = manifest_args(&repo.join("deploy/k8s/collect.yaml"));
    let collect: Vec<String> = collect.into_iter().map(local).collect();
    let refs: Vec<&str> = collect.iter().map(|s| s.as_str()).collect();
    let o = wdd_env(
        &server,
        &refs,
        &[("WDD_CACHE_SECRET_FILE", &secret_env(&collect_env))],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert_eq!(records(&dir.path().join("results/curves.jsonl")).len(), 6);
    // The pods wrote keyed entries: a reader without the secret cannot check them.
    let o = wdd_env(
        &server,
        &["cache", "verify", "--cache", "s3://my-bucket/wdd"],
        &[],
    );
    assert!(
        text(&o).contains("keyed entries not checked"),
        "{}",
        text(&o)
    );
}

#[test]
fn the_slurm_scripts_run_as_written_and_rerun_one_task() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    std::fs::write(input.join("broken.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n").unwrap();
    let broken_shard = wdd::shard::shard_of("broken.off", 3);
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let secret = dir.path().join("cache.secret");
    std::fs::write(&secret, "a cache secret for the scripts\n").unwrap();
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&secret, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    let script = |name: &str, vars: &[(&str, String)]| {
        Command::new("bash")
            .arg(repo.join("deploy/slurm").join(name))
            .env("WDD", env!("CARGO_BIN_EXE_wdd"))
            .env("WDD_RUN", "nightly")
            .env("WDD_INPUT", &input)
            .env("WDD_CACHE", dir.path().join("shared-cache"))
            .env("WDD_LOCAL_CACHE", dir.path().join("node-local"))
            .env("WDD_OUT", dir.path().join("out"))
            .env("SLURM_CPUS_PER_TASK", "1")
            .env("WDD_CACHE_SECRET_FILE", &secret)
            .env_remove("WDD_SHARDS")
            .envs(vars.iter().map(|(k, v)| (*k, v.as_str())))
            .output()
            .unwrap()
    };
    for id in 0..3 {
        let o = script(
            "wdd-array.sh",
            &[
                ("SLURM_ARRAY_TASK_ID", id.to_string()),
                ("SLURM_ARRAY_TASK_MIN", "0".into()),
                ("SLURM_ARRAY_TASK_COUNT", "3".into()),
            ],
        );
        // The task with the broken mesh fails (after the rest of its shard is done).
        assert_eq!(
            o.status.code() == Some(0),
            id != broken_shard,
            "task {id}: {}",
            text(&o)
        );
    }
    // `sbatch --array=1 ... WDD_SHARDS=3`: the rerun is still shard 1 of 3.
    let o = script(
        "wdd-array.sh",
        &[
            ("SLURM_ARRAY_TASK_ID", "1".into()),
            ("SLURM_ARRAY_TASK_MIN", "1".into()),
            ("SLURM_ARRAY_TASK_COUNT", "1".into()),
            ("WDD_SHARDS", "3".into()),
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(if broken_shard == 1 { 1 } else { 0 }),
        "{}",
        text(&o)
    );
    assert!(text(&o).contains("shard 1/3"), "{}", text(&o));
    let o = script("wdd-collect.sh", &[]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "a failed mesh fails the collection"
    );
    assert!(text(&o).contains("failed: broken.off: "), "{}", text(&o));
    let merged = records(&dir.path().join("out/curves.jsonl"));
    assert_eq!(
        merged.len(),
        7,
        "every mesh has its record, the broken one an error"
    );
    assert_eq!(merged.iter().filter(|r| r["status"] == "ok").count(), 6);
}

#[test]
fn a_store_that_goes_away_mid_run_costs_caching_not_the_run() {
    let server = S3Server::start(&["wdd"]);
    let env = server.env();
    let dir = tempfile::tempdir().unwrap();
    let input = sharded_collection(dir.path());
    let out = dir.path().join("out.jsonl");
    let mut child = Command::new(env!("CARGO_BIN_EXE_wdd"))
        .args([
            "ingest",
            input.to_str().unwrap(),
            "--cache",
            "s3://wdd/gone",
        ])
        .args(["--local-cache", dir.path().join("l").to_str().unwrap()])
        .args(["--out", out.to_str().unwrap()])
        .envs(env)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let mut log: Vec<String> = lines
        .by_ref()
        .map_while(Result::ok)
        .take_while(|l| !l.starts_with("[1/"))
        .collect();
    drop(server); // the store stops answering
    log.extend(lines.map_while(Result::ok));
    let status = child.wait().unwrap();
    let log = log.join("\n");
    assert_eq!(status.code(), Some(0), "{log}");
    assert!(log.contains("object store unavailable"), "{log}");
    assert!(log.contains("cache writes failed"), "{log}");
    // The curves are those of a run on a local cache.
    let local = dir.path().join("local.jsonl");
    let o = Command::new(env!("CARGO_BIN_EXE_wdd"))
        .args(["ingest", input.to_str().unwrap(), "--cache"])
        .arg(dir.path().join("plain"))
        .args(["--out", local.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0));
    assert_eq!(curves(&records(&out)), curves(&records(&local)));
}
