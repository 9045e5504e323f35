#![allow(dead_code)]
use sphch::config::{self, SceneConfig};
use sphch::scene::Scene;

/// The embedded validation scene with `--set`-style overrides.
pub fn config(overrides: &[&str]) -> SceneConfig {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    config::parse(config::VALIDATION_SCENE, "validation", &o).expect("valid test scene")
}

pub fn scene(overrides: &[&str]) -> Scene {
    Scene::build(config(overrides)).expect("scene builds")
}

pub fn sphch() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_sphch"))
}
