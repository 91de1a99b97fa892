//! Widgets, plots, the trend strip, the palette, keyboard focus and the
//! platform's file and clipboard services. They read the state and queue
//! commands, all through the [`Pieces`] a frame hands out; they know no panel.

pub mod a11y;
pub mod fonts;
pub mod palette;
pub mod pieces;
pub mod platform;
pub mod plots;
pub mod trend;
pub mod widgets;

pub use pieces::Pieces;
