//! Fuzz target: the manifest CSV reader. Any bytes give rows or a typed error; every row it
//! keeps has a path, relative to the manifest's folder unless absolute.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let base = std::path::Path::new("/collection/list.csv");
    if let Ok((inputs, skipped)) = wdd::inputs::parse_manifest(data, base) {
        for i in &inputs {
            assert!(!i.name.is_empty());
            let rel = std::path::Path::new(&i.name).is_relative();
            assert!(!rel || i.file.starts_with("/collection") || i.name.contains('\u{fffd}'));
        }
        assert!(skipped.iter().all(|s| s.lost));
    }
});
