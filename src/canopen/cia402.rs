//! cia402 (in progress)
