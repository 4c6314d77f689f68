//! Models of the shade kinds (`nodes/shade/`).

pub mod phong;
