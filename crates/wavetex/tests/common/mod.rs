//! Helpers shared by the facade's integration tests (each test binary that needs them declares
//! `mod common;`).

#![allow(dead_code)]

pub mod counting;
