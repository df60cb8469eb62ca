#![no_main]
//! Fuzzes the readers with a `.ply` file name (content sniffing still applies: bytes starting
//! with `ply\n` are read as PLY whatever the name).

use libfuzzer_sys::fuzz_target;

mod common;

fuzz_target!(|data: &[u8]| common::check_reader(data, "fuzz.ply"));
