//! What a run reports: each mesh's record (one JSON line or CSV row, in input order) and the
//! end-of-run summary, whose counts add up to the number of input items.

use super::Stage;
use crate::histogram;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One mesh's line of output: written by `wdd ingest` and read back by
/// [`crate::record::read_jsonl`] (fields added since the first release default when absent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshRecord {
    /// Name (manifest path, or path relative to the input folder).
    pub path: String,
    /// Class, when known.
    pub class: Option<String>,
    /// Whether the mesh has a curve.
    pub status: Status,
    /// Failing stage, for errors.
    pub stage: Option<Stage>,
    /// The failure, for errors.
    pub error: Option<String>,
    /// The mesh's content key (canonical geometry).
    pub key: Option<String>,
    /// The curve's key.
    pub curve_key: Option<String>,
    /// Vertices after clean-up.
    pub n_vertices: Option<usize>,
    /// Faces after clean-up.
    pub n_faces: Option<usize>,
    /// Filter name (empty in records older than the field).
    #[serde(default)]
    pub filter: String,
    /// Curve x-axis (`unit` when absent: a hand-made line; wdd always writes it).
    #[serde(default = "crate::curve::Axis::legacy")]
    pub axis: crate::curve::Axis,
    /// `"exact"` or `"sampled"`.
    pub mode: Option<String>,
    /// Hash of every result-affecting parameter ([`Config::params_hash`]; empty in records
    /// older than the field).
    #[serde(default)]
    pub params_hash: String,
    /// The distance the parameters compare curves by (`curve.distance`): what `wdd matrix`,
    /// `wdd index` and `wdd knn` take when not told. Absent in records older than the field,
    /// which were compared by Fréchet, the default then.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance: Option<crate::curve::DistanceKind>,
    /// Curve x values.
    pub x: Option<Vec<f64>>,
    /// Curve CDF values.
    #[serde(rename = "F", default)]
    pub f: Option<Vec<f64>>,
    /// What is unusual about this mesh's result ([`crate::degenerate`]); under
    /// `pipeline.strict` a mesh with warnings fails instead.
    #[serde(default)]
    pub warnings: Vec<crate::degenerate::Warning>,
    /// What combined descriptors need besides the curve (with `collection.descriptor` a
    /// combination): the other curve, ShapeDNA, D2 ([`crate::combine::Parts`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parts: Option<crate::combine::Parts>,
    /// Stages computed for this mesh in this run (the rest came from the cache).
    #[serde(default)]
    pub computed: Vec<Stage>,
    /// The build of the exact pair pass, when this run computed the histogram.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernel: Option<histogram::Kernel>,
}

/// A mesh record's outcome.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// It has a curve.
    Ok,
    /// A stage failed (`stage` and `error` say which and why).
    Error,
}

impl Status {
    /// `"ok"` or `"error"`, as in the records.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Error => "error",
        }
    }
}

/// Per-stage counts of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StageCount {
    /// Artifacts computed.
    pub computed: usize,
    /// Artifacts taken from the cache (or not needed because a later one was cached).
    pub reused: usize,
    /// Seconds spent computing.
    pub seconds: f64,
}

/// A failed mesh.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Failure {
    /// Name.
    pub path: String,
    /// Stage.
    pub stage: Stage,
    /// Reason.
    pub reason: String,
}

/// What became of every input item; the four outcomes add up to `inputs`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Items of the input: every listed mesh, plus every entry that lost one (a manifest row
    /// without a path, a dangling link) or was passed over (a symbolic-link loop).
    pub inputs: usize,
    /// Meshes with a curve.
    pub ok: usize,
    /// Meshes and entries that failed.
    pub failed: usize,
    /// Entries passed over without losing a mesh.
    pub skipped: usize,
    /// Meshes not finished because the run was stopped (never started, or stopped in flight).
    pub not_started: usize,
}

/// The end-of-run summary (`--summary FILE.json`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// The outcome of every input item (see [`Summary::recount`]).
    pub counts: Counts,
    /// Meshes with a curve.
    pub ok: usize,
    /// Of `ok`, how many are point clouds (no faces).
    pub clouds: usize,
    /// Meshes and input entries that failed.
    pub failed: Vec<Failure>,
    /// Entries of the input passed over while listing it without losing a mesh (symbolic-link
    /// loops).
    pub skipped: Vec<Failure>,
    /// Meshes not finished because the run was stopped, in input order.
    pub not_started: Vec<String>,
    /// How many of `not_started` were in flight (started, stopped inside a stage; the stages
    /// they finished are cached).
    pub stopped_in_flight: usize,
    /// Per stage.
    pub stages: BTreeMap<Stage, StageCount>,
    /// Cache writes that failed (the run went on without caching them).
    pub cache_write_failures: usize,
    /// Cache entries the secret rejected in this run (plain ones, or MACs that fail), each
    /// counted once: none was served; each was recomputed and replaced.
    pub cache_rejected: usize,
    /// Keyed cache entries this run could not check for want of a secret (recomputed, left).
    pub cache_keyed_unread: usize,
    /// Whether the run was stopped early (Ctrl-C).
    pub interrupted: bool,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// [`Config::params_hash`].
    pub params_hash: String,
}

impl Summary {
    /// A warning when the curves mix point clouds and meshes under vertex pair weights: each
    /// counts pairs of its own points, which sample the surface differently (a mesh more
    /// densely where it is finely triangulated), so a scan's curve lies far from its own
    /// mesh's; area weights compare the surfaces (docs/retrieval.md, "Clouds against their
    /// meshes").
    pub fn mixed_sampling(&self, weights: crate::histogram::PairWeights) -> Option<String> {
        let meshes = self.ok - self.clouds;
        (self.clouds > 0 && meshes > 0 && weights.is_vertex()).then(|| {
            let clouds = self.clouds;
            format!(
                "{clouds} point cloud{} and {meshes} mesh{} under vertex pair weights: their \
                 curves count pairs of differently sampled points, so a scan is far from its own \
                 mesh; --pair-weights area (histogram.weights = \"area\") compares the surfaces",
                if clouds == 1 { "" } else { "s" },
                if meshes == 1 { "" } else { "es" },
            )
        })
    }

    /// Adds what listing the input found: entries that lost a mesh fail, the others are
    /// skipped. Call before [`Summary::recount`].
    pub fn add_listing(&mut self, skipped: Vec<crate::inputs::Skipped>) {
        for s in skipped {
            let f = Failure {
                path: s.path,
                stage: Stage::Mesh,
                reason: s.reason,
            };
            if s.lost {
                self.failed.push(f);
            } else {
                self.skipped.push(f);
            }
        }
        self.recount();
    }

    /// Sets [`Summary::counts`] from the lists.
    pub fn recount(&mut self) {
        let (failed, skipped, not_started) = (
            self.failed.len(),
            self.skipped.len(),
            self.not_started.len(),
        );
        self.counts = Counts {
            inputs: self.ok + failed + skipped + not_started,
            ok: self.ok,
            failed,
            skipped,
            not_started,
        };
    }

    /// `N inputs: a ok, b failed, c skipped, d not started`.
    pub fn line(&self) -> String {
        let c = &self.counts;
        let mut s = format!(
            "{} inputs: {} ok, {} failed, {} skipped, {} not started",
            c.inputs, c.ok, c.failed, c.skipped, c.not_started
        );
        if self.stopped_in_flight > 0 {
            s.push_str(&format!(
                " ({} of them stopped in flight; their finished stages are cached)",
                self.stopped_in_flight
            ));
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record reads back as the record written, for an ok and an error line; a line from
    /// before `params_hash`, `filter`, `warnings` and `computed` existed still reads.
    #[test]
    fn mesh_records_round_trip() {
        let ok = MeshRecord {
            path: "a/cat0.off".into(),
            class: Some("cat".into()),
            status: Status::Ok,
            stage: None,
            error: None,
            key: Some("k".into()),
            curve_key: Some("c".into()),
            n_vertices: Some(10),
            n_faces: Some(16),
            filter: "wave".into(),
            axis: crate::curve::Axis::Zscore,
            mode: Some("exact".into()),
            params_hash: "h".into(),
            distance: Some(crate::curve::DistanceKind::Frechet),
            x: Some(vec![0.0, 0.1 + 0.2, 1.0]),
            f: Some(vec![0.0, 1.0 / 3.0, 1.0]),
            warnings: vec![crate::degenerate::Warning::Components { components: 2 }],
            parts: Some(crate::combine::Parts {
                descriptor: "heat+wave+0.25d2".into(),
                curves: [(
                    "wave".to_string(),
                    crate::combine::PartCurve {
                        x: vec![-1.5, 0.25, 2.0],
                        f: vec![0.0, 0.5, 1.0],
                    },
                )]
                .into(),
                dna: vec![1.0 / 3.0, 7.25],
                d2: vec![0.1, 0.9],
                hks: vec![-0.5, 0.125],
            }),
            computed: vec![Stage::Mesh, Stage::Curve],
            kernel: Some(histogram::Kernel::Avx2),
        };
        let err = MeshRecord {
            status: Status::Error,
            stage: Some(Stage::Eigen),
            error: Some("no convergence".into()),
            x: None,
            f: None,
            kernel: None,
            parts: None,
            ..ok.clone()
        };
        for r in [ok, err] {
            let line = serde_json::to_string(&r).unwrap();
            assert_eq!(serde_json::from_str::<MeshRecord>(&line).unwrap(), r);
        }
        let old = r#"{"path":"p","class":null,"status":"ok","x":[0,1],"F":[0,1]}"#;
        let r: MeshRecord = serde_json::from_str(old).unwrap();
        assert_eq!((r.params_hash.as_str(), r.filter.as_str()), ("", ""));
        assert!(r.warnings.is_empty() && r.computed.is_empty());
        // A record without an axis or a distance is read as the defaults it was written under.
        assert_eq!((r.axis, r.distance), (crate::curve::Axis::Unit, None));
    }

    /// Clouds mixed with meshes under vertex weights are warned about, naming both counts
    /// and the remedy; clouds alone, meshes alone or area weights are not.
    #[test]
    fn mixing_clouds_and_meshes_under_vertex_weights_is_warned_about() {
        use crate::histogram::PairWeights::{Area, Vertex};
        let s = |ok, clouds| Summary {
            ok,
            clouds,
            ..Default::default()
        };
        let w = s(5, 2).mixed_sampling(Vertex).unwrap();
        assert!(w.starts_with("2 point clouds and 3 meshes"), "{w}");
        let one = s(2, 1).mixed_sampling(Vertex).unwrap();
        assert!(one.starts_with("1 point cloud and 1 mesh under"), "{one}");
        assert!(w.contains("--pair-weights area"), "{w}");
        assert_eq!(s(5, 2).mixed_sampling(Area), None);
        assert_eq!(s(5, 0).mixed_sampling(Vertex), None);
        assert_eq!(s(5, 5).mixed_sampling(Vertex), None);
    }

    /// Every input item lands in exactly one count, and the line says the same figures.
    #[test]
    fn summary_counts_add_up() {
        let mut s = Summary {
            ok: 3,
            failed: vec![Failure {
                path: "bad.off".into(),
                stage: Stage::Mesh,
                reason: "x".into(),
            }],
            not_started: vec!["late.off".into()],
            ..Default::default()
        };
        s.add_listing(vec![
            crate::inputs::Skipped {
                path: "m.csv:3".into(),
                reason: "row has no path".into(),
                lost: true,
            },
            crate::inputs::Skipped {
                path: "loop".into(),
                reason: "folder already visited".into(),
                lost: false,
            },
        ]);
        let c = s.counts;
        assert_eq!(
            (c.inputs, c.ok, c.failed, c.skipped, c.not_started),
            (7, 3, 2, 1, 1)
        );
        assert_eq!(c.ok + c.failed + c.skipped + c.not_started, c.inputs);
        assert_eq!(
            s.line(),
            "7 inputs: 3 ok, 2 failed, 1 skipped, 1 not started"
        );
    }
}
