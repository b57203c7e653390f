//! Fuzz target: the OBJ loader (parse, then clean-up), which must return a valid mesh or
//! a typed error, never panic, never allocate what a header merely claims.
#![no_main]

include!("mesh_common.rs");

libfuzzer_sys::fuzz_target!(|data: &[u8]| check_mesh(data, wdd::mesh::Format::Obj));
