//! Test-only helpers shared by the workspace's test binaries (never a normal dependency):
//!
//! - [`alloc`]: the counting global allocator the no-allocation tests install, counting per
//!   thread inside [`alloc::allocations_in`];
//! - `lockstep` (feature `lockstep`): the gateway against the in-process simulator over the
//!   in-memory bus on a virtual clock, as the gateway tests set it up: the lockstep settings,
//!   a recording observer, a run with the time limit, an in-process run plan.

pub mod alloc;
#[cfg(feature = "lockstep")]
pub mod lockstep;
