//! Fuzz target: `pipeline.toml`. Any text gives a validated configuration or a typed error;
//! a configuration that parses must survive a write-and-read round trip unchanged.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(cfg) = wdd::config::Config::from_toml(text, "fuzz.toml") {
        let again = toml::to_string(&cfg).expect("a parsed config serialises");
        let back = wdd::config::Config::from_toml(&again, "again.toml").expect("round trip");
        assert_eq!(back.params_hash(), cfg.params_hash());
    }
});
