//! Widgets ratatui does not have.

mod signed_gauge;

pub use signed_gauge::SignedGauge;
