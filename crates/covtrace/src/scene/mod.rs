//! Scene loading: Mitsuba XML to a located property tree, then to render objects.
pub mod props;
