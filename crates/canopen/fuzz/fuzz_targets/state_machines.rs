//! The receiving state machines on arbitrary frame sequences (see
//! `hilgate_canopen_fuzz::state_machines`).
#![cfg_attr(feature = "libfuzzer", no_main)]

#[cfg(feature = "libfuzzer")]
libfuzzer_sys::fuzz_target!(|data: &[u8]| hilgate_canopen_fuzz::state_machines(data));

#[cfg(not(feature = "libfuzzer"))]
fn main() {
    hilgate_canopen_fuzz::replay_args(hilgate_canopen_fuzz::state_machines);
}
