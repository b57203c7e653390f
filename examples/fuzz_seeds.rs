//! Writes the seed corpora of the fuzz targets in `fuzz/` (`cargo run --release --example
//! fuzz_seeds -- fuzz/corpus`): small meshes in every format and encoding (including polygons,
//! comments, normals and texture coordinates), manifests, `pipeline.toml` variants and one
//! cache entry of every stage, taken from a real run of the pipeline on a small mesh.

use std::path::{Path, PathBuf};
use wdd::cache::Cache;
use wdd::mesh::{synth, write};

fn put(dir: &Path, name: &str, bytes: &[u8]) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join(name), bytes).unwrap();
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = PathBuf::from(std::env::args().nth(1).unwrap_or("fuzz/corpus".into()));
    let meshes = [
        ("tri", synth::strip(1.0, 1.0, 1, 1)),
        ("strip", synth::strip(2.0, 1.0, 4, 2)),
        ("sphere", synth::icosphere(1)),
        ("torus", synth::torus(2.0, 0.6, 6, 4)),
    ];
    for (name, m) in &meshes {
        let mut b = Vec::new();
        write::write_off(m, &mut b)?;
        put(&root.join("mesh_off"), &format!("{name}.off"), &b);
        let mut b = Vec::new();
        write::write_obj(m, &mut b)?;
        put(&root.join("mesh_obj"), &format!("{name}.obj"), &b);
        for (enc, tag) in [
            (write::PlyEncoding::Ascii, "ascii"),
            (write::PlyEncoding::BinaryLittleEndian, "binary"),
        ] {
            let mut b = Vec::new();
            write::write_ply(m, enc, &mut b)?;
            put(&root.join("mesh_ply"), &format!("{name}-{tag}.ply"), &b);
        }
    }
    // Syntax the writers do not produce.
    put(
        &root.join("mesh_off"),
        "quads-comments.off",
        b"# a comment\nOFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n",
    );
    put(
        &root.join("mesh_off"),
        "coff.off",
        b"COFF\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2\n",
    );
    put(
        &root.join("mesh_obj"),
        "full.obj",
        b"o thing\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\ng g1\nusemtl m\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -4 -2 -1\n",
    );
    put(
        &root.join("mesh_ply"),
        "props.ply",
        b"ply\nformat ascii 1.0\ncomment x\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 1\n1 0 0 2\n0 1 0 3\n3 0 1 2\n",
    );
    let m = root.join("manifest");
    put(&m, "plain.csv", b"path,class\na.off,cat\nsub/b.ply,dog\n");
    put(
        &m,
        "odd.csv",
        b"# comment\nclass,path,extra\ncat,\"with space.obj\",1\n,caf\xe9.off\n,\n\"unterminated\n",
    );
    let c = root.join("config");
    put(&c, "pipeline.toml", &std::fs::read("pipeline.toml")?);
    put(&c, "empty.toml", b"");
    put(
        &c,
        "some.toml",
        b"[eigen]\nk = 50\n[embedding]\nfilter = \"heat\"\n[histogram.pairs]\nmode = \"sampled\"\neps = 0.01\nalpha = 0.01\nseed = 3\n[pipeline]\nmemory_budget = \"8GiB\"\n",
    );
    // One entry of every stage: run the pipeline on a small mesh into a scratch cache.
    let scratch = std::env::temp_dir().join(format!("wdd-fuzz-seeds-{}", std::process::id()));
    let cache = Cache::open(&scratch);
    let mesh_file = scratch.join("m.off");
    std::fs::create_dir_all(&scratch)?;
    write::save(&synth::icosphere(1), &mesh_file)?;
    let input = wdd::inputs::Input {
        file: mesh_file,
        name: "m.off".into(),
        class: None,
    };
    let cfg = wdd::config::Config::default();
    wdd::pipeline::ingest(vec![input], &cfg, &cache, &Default::default(), |_| {});
    let e = root.join("cache_entry");
    for listed in cache.store().list()? {
        let blob = cache
            .store()
            .get(&listed.stage, &listed.key)?
            .expect("listed");
        let code = wdd::cache::STAGES
            .iter()
            .position(|s| *s == listed.stage)
            .expect("known stage") as u8;
        // Mode byte: stage << 1, raw entry (low bit 0).
        let mut raw = vec![code << 1];
        raw.extend_from_slice(&blob);
        put(&e, &format!("{}.raw", listed.stage), &raw);
        // Wrapped mode: the payload only, with its record length in front.
        let meta_len = u64::from_le_bytes(blob[72..80].try_into()?) as usize;
        let array_at = wdd::cache::entry::HEADER + meta_len.div_ceil(64) * 64;
        let mut wrapped = vec![(code << 1) | 1];
        wrapped.extend_from_slice(&(meta_len as u16).to_le_bytes());
        wrapped.extend_from_slice(&blob[wdd::cache::entry::HEADER..][..meta_len]);
        wrapped.extend_from_slice(&blob[array_at..]);
        put(&e, &format!("{}.wrapped", listed.stage), &wrapped);
    }
    std::fs::remove_dir_all(&scratch)?;
    println!("seeds written to {}", root.display());
    Ok(())
}
