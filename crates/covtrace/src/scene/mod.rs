//! Scene loading: Mitsuba XML to a located property tree, then to render objects.
pub mod props;
pub mod spectrum;
pub mod upgrade;
pub mod xml;

pub use xml::{dump_tree, parse_file, parse_str};

#[cfg(test)]
mod tests;
