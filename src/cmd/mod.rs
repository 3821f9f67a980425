//! One module per command that has no other home (the layout issue #22 moves the others here).

pub mod calibrate;
pub mod project;
