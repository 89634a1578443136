//! hilgate gateway library.
