//! `volgraph::fuzzing::node_folder` under libFuzzer.
#![no_main]
libfuzzer_sys::fuzz_target!(init: volgraph::fuzzing::init(), |data: &[u8]| {
    volgraph::fuzzing::node_folder(data);
});
