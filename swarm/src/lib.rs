//! Swarm pushing, thesis chapter 4, as pure math: the task density (4.2)–(4.3), Voronoi
//! cells clipped to the arena, their weighted centroids (4.1), the direction law (4.5),
//! the four-zone potential field (4.6)–(4.8) and dynamic average consensus (§4.4).

pub mod centroid;
pub mod consensus;
pub mod density;
pub mod potential;
pub mod slab;
pub mod voronoi;

pub use mechanics::P2;
