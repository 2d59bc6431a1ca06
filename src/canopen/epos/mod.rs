//! epos (in progress)
