//! Every wire decoder on arbitrary frames (see `hilgate_canopen_fuzz::wire_decoders`).
#![cfg_attr(feature = "libfuzzer", no_main)]

#[cfg(feature = "libfuzzer")]
libfuzzer_sys::fuzz_target!(|data: &[u8]| hilgate_canopen_fuzz::wire_decoders(data));

#[cfg(not(feature = "libfuzzer"))]
fn main() {
    hilgate_canopen_fuzz::replay_args(hilgate_canopen_fuzz::wire_decoders);
}
