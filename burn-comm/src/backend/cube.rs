//! The CubeCL backend (wgpu, behind the `wgpu` feature) runs the composite default bodies.

use burn::backend::Cube;

use super::DiscretizeBackend;

impl DiscretizeBackend for Cube {}
