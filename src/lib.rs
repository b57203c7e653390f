pub mod eigen;
pub mod mesh;
pub mod operators;
