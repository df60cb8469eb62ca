#![no_main]
//! Fuzzes the readers with a `.csv` file name (content sniffing still applies).

use libfuzzer_sys::fuzz_target;

mod common;

fuzz_target!(|data: &[u8]| common::check_reader(data, "fuzz.csv"));
