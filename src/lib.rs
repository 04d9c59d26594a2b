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
//!
//! A tour of the stages on the Cornell box, one call each (what [`pipeline::run`] does):
//!
//! ```
//! use radiosity::form_factor::{self, blockers::Blockers, ElementGeometry, TransferContext};
//! use radiosity::{mesh, pipeline, progress::Progress, reconstruct, scene, solve, visibility};
//!
//! // Scene: polygons with reflectance and emitted radiance.
//! let scene = scene::cornell_box();
//! // Mesh: about 300 elements; nodes shared within each surface.
//! let (mesh, _) = mesh::mesh(&scene, mesh::Resolution::ElementCount(300)).unwrap();
//! // Form factors: closed-form kernel times shadow-ray visibility.
//! let rays = visibility::Visibility::new(&pipeline::scene_triangles(&scene), visibility::Backend::Auto).unwrap();
//! let blockers = Blockers::new(&scene);
//! let edges = form_factor::edges::PolygonEdges::new(&scene, &mesh);
//! let context = TransferContext { visibility: &rays, blockers: &blockers, shadow_rays: 4, offset: 1e-5, edges: &edges };
//! let geometry = ElementGeometry::of_mesh(&mesh);
//! let settings = form_factor::FormFactorSettings::default();
//! let (f, _) = form_factor::compute(&mesh, &geometry, &context, &settings, &Progress::none());
//! // Solve (I - rho F) B = E.
//! let system = solve::System::new(&f, &mesh, &scene);
//! let solution = solve::solve(&system, &solve::SolverSettings::default(), &Progress::none()).unwrap();
//! assert!(solution.report.residual < 1e-6);
//! // Light only adds: every element is at least as bright as its own emission.
//! assert!(solution.radiosity.iter().zip(&system.emission).all(|(b, e)| (0..3).all(|c| b[c] >= e[c])));
//! // Reconstruct vertex radiosity for display and export.
//! let lit = reconstruct::average(&mesh, &solution.radiosity);
//! assert_eq!(lit.positions.len(), mesh.nodes.len());
//! ```

pub mod evaluate;
pub mod form_factor;
pub mod info;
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
