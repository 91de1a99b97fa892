//! One file per feature, each drawing itself from the [`Pieces`](crate::app::view::Pieces)
//! it is handed (state, the command queue, the view's widgets), never from the
//! whole app: the full screen, embed mode, reflex, posture, fit, manoeuvres,
//! compare, speed.

pub mod compare;
pub mod embed;
pub mod fit;
pub mod manoeuvres;
pub mod posture;
pub mod reflex;
pub mod screen;
pub mod speed;
