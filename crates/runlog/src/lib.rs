//! Run logging to MCAP (work in progress).
