//! Radiosity: physically based diffuse global illumination by the radiosity method.
//!
//! The pipeline, one module per stage:
//!
//! ```text
//! scene -> mesh -> form_factor (+ visibility) -> solve -> reconstruct -> render / io
//! ```
//!
//! Units are metres and watts: radiosity `B` and exitance `E` in W/m^2, radiance
//! `L = B / pi` in W/(m^2 sr). [`pipeline::run`] runs every stage with one set of
//! [`pipeline::Settings`].

pub mod evaluate;
pub mod form_factor;
pub mod io;
pub mod memory;
pub mod mesh;
pub mod pipeline;
pub mod progress;
pub mod reconstruct;
pub mod render;
pub mod scene;
pub mod solve;
pub mod visibility;
