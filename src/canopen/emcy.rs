//! emcy (in progress)
