//! End-to-end tests of the `nadir` binary: one test binary, a module per area.

mod util;

mod acceptance;
mod cli;
mod colour;
mod colours;
mod embedding;
mod example_scene;
mod inputs;
mod mosaic;
#[cfg(feature = "zenoh")]
mod network;
mod rtsp;
mod sim;
mod site;
mod tags;
#[cfg(feature = "web")]
mod web;
