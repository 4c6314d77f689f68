//! `volgraph::fuzzing::volume` with the Nrrd loader under libFuzzer.
#![no_main]
use volgraph::fuzzing::{VolumeFormat, volume};
libfuzzer_sys::fuzz_target!(init: volgraph::fuzzing::init(), |data: &[u8]| {
    volume(VolumeFormat::Nrrd, data);
});
