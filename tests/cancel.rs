//! A stop request ([`wdd::cancel::request`]) ends the long library calls with an interrupted
//! error, and [`wdd::cancel::reset`] re-arms them. Its own test binary: the flag is
//! process-wide, so it must not stop other tests. One test function, so its steps run in order.

use wdd::config::Config;
use wdd::pipeline::{self, Timings};
use wdd::run::{self, Plan, RunError};
use wdd::shard::Shard;

#[test]
fn a_stop_interrupts_and_a_reset_rearms() {
    let mesh = wdd::mesh::synth::icosphere(3);
    let mut cfg = Config::default();
    cfg.eigen.k = 20;
    let dir = tempfile::tempdir().unwrap();
    let store = wdd::cache::FileStore::new(dir.path());
    let listing = [wdd::inputs::Input {
        file: "a.off".into(),
        name: "a.off".into(),
        class: None,
    }];
    run::put_plan(
        &store,
        &Plan::new("r", Shard { index: 0, count: 1 }, &listing, "p".into()),
    )
    .unwrap();

    wdd::cancel::request();
    match pipeline::compute(&mesh, &cfg, Timings::default()) {
        Err(e) => assert!(e.is_interrupted(), "{e}"),
        Ok(_) => panic!("computed after a stop"),
    }
    assert!(matches!(
        run::collect_with(&store, "r", None, &mut |_, _| {}),
        Err(RunError::Interrupted)
    ));

    wdd::cancel::reset();
    let c = pipeline::compute(&mesh, &cfg, Timings::default()).unwrap();
    assert_eq!(c.curve.x.len(), cfg.histogram.bins + 1);
    let got = run::collect_with(&store, "r", None, &mut |_, _| {}).unwrap();
    assert_eq!(got.unfinished.len(), 1);
}
