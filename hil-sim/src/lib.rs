//! hil-sim: the emulator that stands in for the machine.
