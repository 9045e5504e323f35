//! The scene file: TOML parsed into types. Each choice (free energy, initial condition, scheme,
//! solver) is an enum whose variant carries exactly its own keys, checked next to its definition
//! (`model.rs`, `initial.rs`, `time.rs`, `solver.rs`; `domain.rs`, `kernel.rs`, `output.rs` for the
//! rest). `--set KEY=VALUE` edits the document before its keys are sorted out (`overrides.rs`),
//! and `sections.rs` tells a key of another variant (ignored, with a note) from a key that does
//! not exist (refused).

mod domain;
mod initial;
mod kernel;
mod model;
mod output;
mod overrides;
mod sections;
mod solver;
mod time;

pub use domain::{Arrangement, Domain, Shape};
pub use initial::{
    InitialConfig, InitialFile, Layer, Layers, TernaryLayer, TernaryLayers, TernaryUniformNoise,
    UniformNoise,
};
pub use kernel::{KernelConfig, KernelKind, KernelWidth, LaplacianKind};
pub use model::{
    BinaryModel, FreeEnergyConfig, Mobility, ModelConfig, TernaryMobility, TernaryModel,
    ThermalNoiseConfig, TERNARY_TAG,
};
pub use output::OutputConfig;
pub use solver::{CgConfig, SolverConfig, SolverKind};
pub use time::{ExplicitConfig, Scheme, SemiImplicitConfig, StepControl, TimeConfig};

use crate::bad_input;
use crate::error::{Error, Result};
use sections::{de, sort, Layout, Source, Variant};
use serde::Serialize;
use std::path::Path;
use toml::{Table, Value};

/// The paper's validation scene (§3.1), embedded so `sphch run` works without a file.
pub const VALIDATION_SCENE: &str = include_str!("../../configs/validation.toml");
/// The paper's membrane scene (§3.2), embedded for the benchmarks.
pub const MEMBRANE_SCENE: &str = include_str!("../../configs/membrane.toml");
/// `configs/ternary-periodic.toml`, for the benchmark.
pub const TERNARY_SCENE: &str = include_str!("../../configs/ternary-periodic.toml");

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SceneConfig {
    pub name: String,
    pub domain: Domain,
    pub kernel: KernelConfig,
    pub model: ModelConfig,
    pub initial: InitialConfig,
    pub time: TimeConfig,
    pub solver: SolverConfig,
    pub output: OutputConfig,
}

/// A scene and the notes its reading left: keys of another variant that were ignored, snapshot
/// times dropped after t_end. The command line prints them.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub scene: SceneConfig,
    pub notes: Vec<String>,
}

/// Read a scene from `path` (or the embedded validation scene when `None`) and apply overrides.
/// A relative `initial.path` or `domain.path` is relative to the scene file if it is in the file, and to the
/// working directory if it comes from `--set`; it is recorded as an absolute path.
pub fn load(path: Option<&Path>, overrides: &[String]) -> Result<Loaded> {
    match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| bad_input!("cannot read scene file {}: {e}", p.display()))?;
            parse_in(&text, &p.display().to_string(), p.parent(), overrides)
        }
        None => parse_in(
            VALIDATION_SCENE,
            "embedded configs/validation.toml",
            None,
            overrides,
        ),
    }
}

/// Parse scene text with `--set` overrides, for scenes made in code (benchmarks, studies, tests):
/// notes are dropped, relative paths are relative to the working directory.
pub fn parse(text: &str, origin: &str, overrides: &[String]) -> Result<SceneConfig> {
    parse_in(text, origin, None, overrides).map(|l| l.scene)
}

/// Parse scene text whose relative paths are relative to `base` (the scene file's folder).
pub fn parse_in(
    text: &str,
    origin: &str,
    base: Option<&Path>,
    overrides: &[String],
) -> Result<Loaded> {
    let mut doc: Table = toml::from_str(text).map_err(|e| bad_input!("{origin}: {e}"))?;
    if let Some(base) = base {
        rebase_paths(&mut doc, base);
    }
    let overridden = overrides
        .iter()
        .map(|o| overrides::apply_override(&mut doc, o))
        .collect::<Result<Vec<String>>>()?;
    overrides::refuse_non_finite(&doc, "").map_err(|e| bad_input!("{origin}: {e}"))?;
    let src = Source {
        origin,
        text,
        overridden: &overridden,
    };
    let mut notes = Vec::new();
    let mut scene = SceneConfig::from_document(doc, &src, &mut notes)
        .map_err(|e| bad_input!("{origin}: {e}"))?;
    if let InitialConfig::File(f) = &mut scene.initial {
        f.path = std::path::absolute(&f.path)
            .map_err(|e| bad_input!("{origin}: key `initial.path` = {}: {e}", f.path.display()))?;
    }
    if let Some(p) = &mut scene.domain.path {
        *p = std::path::absolute(&*p)
            .map_err(|e| bad_input!("{origin}: key `domain.path` = {}: {e}", p.display()))?;
    }
    Ok(Loaded { scene, notes })
}

/// Every key a scene accepts, as `(key, variant)` pairs, for the keys reference
/// (`docs/keys.md`, checked by `tests/keys.rs`). The keys are those the parser's own layouts
/// offer ([`sections::sort`] records them while a binary scene, a ternary scene and both table
/// forms of `model.mobility` are parsed), plus the keys of an `initial.layers` band, written
/// `initial.layers[k].KEY`. `variant` is `"all"` for a key every variant of its section takes
/// (and for a section's tag), else the condition `SECTION.TAG = "VALUE"`, one pair per variant
/// that takes the key. Nested tables are dotted: `model.mobility.m0`.
#[doc(hidden)]
pub fn accepted_keys() -> Vec<(String, String)> {
    let layouts = sections::recording(|| {
        let mobility = [
            "model.mobility={ kind = \"constant\", value = 1.0 }",
            "model.mobility={ kind = \"degenerate\", m0 = 1.0 }",
        ];
        for (text, set) in [
            (VALIDATION_SCENE, None),
            (TERNARY_SCENE, None),
            (VALIDATION_SCENE, Some(mobility[0])),
            (VALIDATION_SCENE, Some(mobility[1])),
        ] {
            let set: Vec<String> = set.into_iter().map(str::to_string).collect();
            // Only the layouts matter here; the shipped scenes' tests check that they parse.
            let _ = parse(text, "keys", &set);
        }
    });
    let mut keys = Vec::new();
    for l in &layouts {
        let dotted = |k: &str| {
            if l.section.is_empty() {
                k.to_string()
            } else {
                format!("{}.{k}", l.section)
            }
        };
        let all = |k: &str| (dotted(k), "all".to_string());
        keys.extend(l.tag.as_deref().map(all));
        keys.extend(l.common.iter().map(|k| all(k)));
        for (tag, own) in &l.variants {
            for k in own {
                // The top level's keys are `name` and the sections.
                if l.section.is_empty() && SECTIONS.iter().any(|s| s.0 == k.as_str()) {
                    continue;
                }
                keys.push(match &l.tag {
                    Some(t) => (dotted(k), format!("{} = \"{tag}\"", dotted(t))),
                    None => all(k),
                });
            }
        }
    }
    for k in sections::fields_of::<Layer>()
        .iter()
        .chain(sections::fields_of::<TernaryLayer>())
    {
        keys.push((
            format!("initial.layers[k].{k}"),
            "initial.kind = \"layers\"".to_string(),
        ));
    }
    for k in sections::fields_of::<initial::Ring>()
        .iter()
        .chain(sections::fields_of::<initial::TernaryRing>())
    {
        keys.push((
            format!("initial.rings[k].{k}"),
            "initial.kind = \"rings\"".to_string(),
        ));
    }
    keys.sort();
    keys.dedup();
    keys
}

/// A relative `initial.path` written in a scene file is relative to that file.
fn rebase_paths(doc: &mut Table, base: &Path) {
    for section in ["initial", "domain"] {
        let path = doc
            .get_mut(section)
            .and_then(Value::as_table_mut)
            .and_then(|t| t.get_mut("path"));
        if let Some(Value::String(p)) = path {
            if Path::new(p.as_str()).is_relative() {
                *p = base.join(p.as_str()).display().to_string();
            }
        }
    }
}

/// The midpoint of the binodal compositions, to 6 decimals (0.5 for a symmetric f0), or 0.5 for a
/// free energy that does not split. The c = 0.5 iso-line does not exist when the rich phase is
/// below 0.5, as for Flory–Huggins with long chains.
fn default_interface_level(fe: &dyn crate::model::FreeEnergy) -> f64 {
    match crate::model::PhaseDiagram::of(fe) {
        Some(pd) => (0.5 * (pd.binodal.0 + pd.binodal.1) * 1e6).round() / 1e6,
        None => 0.5,
    }
}

/// The sections of a scene; those with `true` are required.
const SECTIONS: [(&str, bool); 7] = [
    ("domain", true),
    ("kernel", true),
    ("model", true),
    ("initial", true),
    ("time", true),
    ("solver", false),
    ("output", false),
];

impl SceneConfig {
    fn from_document(doc: Table, src: &Source, notes: &mut Vec<String>) -> Result<SceneConfig> {
        let mut top = vec!["name"];
        top.extend(SECTIONS.iter().map(|s| s.0));
        let layout = Layout {
            section: "",
            tag: None,
            common: &[],
            variants: &[Variant::new("", &top)],
        };
        let mut doc = sort(doc, &layout, src, notes)?.table;
        let name = match doc.remove("name") {
            Some(Value::String(s)) => s,
            Some(v) => {
                return Err(bad_input!(
                    "key `name`{} = {v}: must be a string",
                    src.locate("name")
                ))
            }
            None => return Err(bad_input!("key `name` is required (the run's name)")),
        };
        let mut section = |name: &str| -> Result<Table> {
            let required = SECTIONS.iter().any(|s| s.0 == name && s.1);
            match doc.remove(name) {
                Some(Value::Table(t)) => Ok(t),
                Some(v) => Err(bad_input!(
                    "key `{name}`{} = {v}: must be a table ([{name}])",
                    src.locate(name)
                )),
                None if required => Err(bad_input!("section [{name}] is required")),
                None => Ok(Table::new()),
            }
        };
        let plain = |name: &str, table: Table, notes: &mut Vec<String>| -> Result<Table> {
            let keys = match name {
                "domain" => sections::fields_of::<Domain>(),
                _ => sections::fields_of::<KernelConfig>(),
            };
            let layout = Layout {
                section: name,
                tag: None,
                common: &[],
                variants: &[Variant::new("", keys)],
            };
            Ok(sort(table, &layout, src, notes)?.table)
        };
        let domain: Domain = de(
            plain("domain", section("domain")?, notes)?,
            "domain",
            "",
            src,
        )?;
        let kernel: KernelConfig = de(
            plain("kernel", section("kernel")?, notes)?,
            "kernel",
            "",
            src,
        )?;
        let model = ModelConfig::from_table(section("model")?, src, notes)?;
        let initial =
            InitialConfig::from_table(section("initial")?, src, notes, model.is_ternary())?;
        let time = TimeConfig::from_table(section("time")?, src, notes)?;
        let solver = SolverConfig::from_table(section("solver")?, src, notes)?;
        // Checked before the phase diagram is searched.
        model.validate()?;
        let level = model.free_energy().map_or(0.5, default_interface_level);
        let output = OutputConfig::from_table(section("output")?, time.t_end, level, src, notes)?;
        let scene = SceneConfig {
            name,
            domain,
            kernel,
            model,
            initial,
            time,
            solver,
            output,
        };
        scene.validate()?;
        Ok(scene)
    }

    pub(crate) fn dim(&self) -> usize {
        self.domain.dim()
    }

    /// Whether the particles are the box's lattice and the operator Brookshaw's: the paper's
    /// scenes, for which the transform solvers and grid snapshots serve.
    pub fn lattice_scene(&self) -> bool {
        self.domain.is_lattice() && self.kernel.laplacian == LaplacianKind::Brookshaw
    }

    /// Every check that can be made without building the scene.
    fn validate(&self) -> Result<()> {
        if self.name.is_empty() || self.name.contains(['/', '\\']) {
            return Err(bad_input!(
                "key `name` = {:?}: must be a non-empty file name (no slashes)",
                self.name
            ));
        }
        let d = &self.domain;
        d.validate()?;
        self.kernel.validate()?;
        let support = self.kernel.support_in_spacings();
        for (a, (&n, b)) in d.particles.iter().zip(&d.boundary).enumerate() {
            if *b == crate::geometry::Boundary::Periodic && (n as f64) <= 2.0 * support {
                return Err(bad_input!(
                    "key `domain.particles` = {:?}: a periodic axis ({a}) needs more than 2 × support = {} particles",
                    d.particles,
                    2.0 * support
                ));
            }
        }
        // The size a scene needs is checked by `crate::memory::check`, which asks the solvers and
        // operators: the configuration imports neither.
        // (A ternary start is checked against the simplex whatever this says.)
        let unit_interval = self
            .model
            .free_energy()
            .is_none_or(|fe| fe.is_logarithmic());
        self.initial
            .validate(unit_interval, d.dim(), d.box_length(d.dim() - 1))?;
        self.time.validate()?;
        self.solver.validate()?;
        if matches!(self.time.scheme, Scheme::ConvexSplitting(_))
            && self
                .model
                .free_energy()
                .is_some_and(|fe| !fe.has_convex_split())
        {
            return Err(bad_input!(
                "key `time.scheme` = \"convex_splitting\" needs a logarithmic free energy (\"regular_solution\" or \"flory_huggins\"): the double well has no convex singular part to treat implicitly; use \"semi_implicit\""
            ));
        }
        if let ModelConfig::Ternary(m) = &self.model {
            let fixed_first_order = self
                .time
                .scheme
                .convex_splitting_control()
                .is_some_and(|t| !t.adaptive && t.order == 1);
            if m.noise.strength > 0.0 && !fixed_first_order {
                return Err(bad_input!(
                    "key `model.noise` = {:e}: thermal noise is drawn per step of fixed length, so it needs `time.adaptive = false` and `time.order = 1` (a step-doubling estimate would measure the noise, and BDF2's weights change its variance)",
                    m.noise.strength
                ));
            }
        }
        let explicit_dt = match &self.time.scheme {
            Scheme::Explicit(e) => Some(e.dt),
            _ => None,
        };
        self.output.validate(self.time.t_end, explicit_dt)
    }

    /// What a scene that runs may not measure as meant: an `output.interface_level` outside the
    /// two phases' compositions (the binodal), where no interface between them passes. `check`
    /// prints these as `warning:` lines, `run` and `resume` on stderr.
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        let Some(fe) = self.model.free_energy() else {
            return w;
        };
        if let Some(pd) = crate::model::PhaseDiagram::of(fe) {
            let (lo, hi) = pd.binodal;
            let level = self.output.interface_level;
            if !(level > lo && level < hi) {
                use crate::numbers::sig;
                w.push(format!(
                    "key `output.interface_level` = {level} lies outside ({}, {}), the compositions of the two phases this free energy forms (its binodal): no interface between them passes through it, so the `interface` column stays near 0; leave the key out for the midpoint, {}",
                    sig(lo),
                    sig(hi),
                    default_interface_level(fe)
                ));
            }
        }
        w
    }

    /// The resolved scene as TOML, every default filled in: `sphch run` takes it without notes
    /// and runs the same scene.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::Output(format!("cannot write the scene: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn set(o: &[&str]) -> Vec<String> {
        o.iter().map(|s| s.to_string()).collect()
    }

    fn loaded(overrides: &[&str]) -> Loaded {
        parse_in(VALIDATION_SCENE, "v.toml", None, &set(overrides)).unwrap()
    }

    #[test]
    fn embedded_validation_scene_parses_without_notes() {
        let l = loaded(&[]);
        assert!(l.notes.is_empty(), "{:?}", l.notes);
        assert_eq!(l.scene.domain.particles, vec![100, 100]);
        assert_eq!(l.scene.kernel.width, KernelWidth::SupportRadius(3.1));
        let ModelConfig::Binary(m) = &l.scene.model else {
            panic!("{:?}", l.scene.model)
        };
        assert_eq!(
            m.free_energy,
            FreeEnergyConfig::RegularSolution(crate::model::RegularSolution {
                omega: 1.0,
                kbt: 0.21
            })
        );
    }

    #[test]
    fn overrides_replace_values_and_the_other_kernel_key() {
        let s = parse(
            VALIDATION_SCENE,
            "v",
            &set(&[
                "domain.particles=[50,50]",
                "kernel.smoothing_length=2.0",
                "name=small",
            ]),
        )
        .unwrap();
        assert_eq!(s.domain.particles, vec![50, 50]);
        assert_eq!(s.kernel.width, KernelWidth::SmoothingLength(2.0));
        assert_eq!(s.name, "small");
    }

    fn err(overrides: &[&str]) -> String {
        match parse(VALIDATION_SCENE, "v", &set(overrides)) {
            Err(Error::BadInput(m)) => m,
            other => panic!("expected bad input for {overrides:?}, got {other:?}"),
        }
    }

    #[test]
    fn bad_values_name_their_key_and_range() {
        assert!(err(&["model.kbt=0"]).contains("model.kbt"));
        assert!(err(&["model.kbt=-1"]).contains("> 0"));
        assert!(err(&["initial.c0=1.2"]).contains("initial.c0"));
        assert!(err(&["domain.particles=[0,100]"]).contains("domain.particles"));
        assert!(err(&["time.dt=0"]).contains("time.dt"));
        assert!(err(&["time.dt=nan"]).contains("time.dt"));
        assert!(err(&["time.t_end=1e-320"]).contains("time.t_end"));
        assert!(err(&["domain.particles=[10,10,10,10]"]).contains("[nx, ny, nz] (3D)"));
        assert!(err(&["domain.particles=[10,10,10]"]).contains("domain.boundary"));
        assert!(err(&["kernel.kind=cubic"]).contains("quintic"));
        assert!(err(&["initial.amplitude=0.5"]).contains("initial.amplitude"));
        assert!(err(&["time.scheme=implicit"]).contains("\"semi_implicit\""));
        assert!(err(&["model.kappa=\"two\""]).contains("model.kappa"));
    }

    #[test]
    fn unknown_keys_are_refused_with_the_keys_that_exist() {
        let m = err(&["model.bogus=1"]);
        assert!(m.contains("`model.bogus` (from --set)"), "{m}");
        assert!(m.contains("omega") && m.contains("kappa"), "{m}");
        assert!(!m.contains("rho_s"), "{m}");
        let m = err(&["time.adaptiv=true"]);
        assert!(m.contains("time.adaptiv") && m.contains("adaptive"), "{m}");
        assert!(err(&["bogus.x=1"]).contains("bogus"));
    }

    #[test]
    fn keys_of_another_variant_are_ignored_with_a_note_and_not_recorded() {
        let l = loaded(&[
            "time.scheme=explicit",
            "time.dt=0.001",
            "time.t_end=1",
            "time.order=2",
            "time.adaptive=true",
            "time.tol=5e-6",
            "time.dt_initial=0.01",
        ]);
        assert!(
            matches!(l.scene.time.scheme, Scheme::Explicit(ExplicitConfig { dt }) if dt == 0.001)
        );
        let joined = l.notes.join("\n");
        for key in ["time.order", "time.adaptive", "time.tol", "time.dt_initial"] {
            assert!(joined.contains(&format!("`{key}`")), "{key}: {joined}");
        }
        assert!(joined.contains("semi_implicit"), "{joined}");
        let toml = l.scene.to_toml().unwrap();
        assert!(!toml.contains("adaptive"), "{toml}");
        let again = parse_in(&toml, "recorded", None, &[]).unwrap();
        assert!(again.notes.is_empty(), "{:?}", again.notes);
        assert_eq!(again.scene, l.scene);

        let l = loaded(&[
            "model.free_energy=double_well",
            "model.rho_s=1",
            "model.c_alpha=0.2",
            "model.c_beta=0.8",
        ]);
        let joined = l.notes.join("\n");
        assert!(
            joined.contains("model.omega") && joined.contains("model.kbt"),
            "{joined}"
        );
        let m = err(&["model.free_energy=flory_huggins"]);
        assert!(m.contains("model.n1") && m.contains("required"), "{m}");
    }

    #[test]
    fn snapshot_times_after_t_end_are_dropped_with_a_note() {
        let l = loaded(&["time.t_end=100"]);
        assert_eq!(l.scene.output.vtk_times, vec![0.0]);
        assert_eq!(l.notes.len(), 1, "{:?}", l.notes);
        assert!(l.notes[0].contains("output.vtk_times") && l.notes[0].contains("500"));
        assert!(l.notes[0].contains("line "), "{}", l.notes[0]);
        assert!(err(&["output.vtk_times=[-1.0]"]).contains("output.vtk_times"));
    }

    #[test]
    fn the_interface_level_follows_the_phase_diagram() {
        let no_level = VALIDATION_SCENE.replace("interface_level = 0.5", "");
        let s = parse(&no_level, "v", &[]).unwrap();
        assert_eq!(s.output.interface_level, 0.5);
        // Flory–Huggins n1 = 100, χ = 0.8: binodal 1.65e-5 and 0.508 (issue #10).
        let fh = set(&[
            "model.free_energy=flory_huggins",
            "model.kbt=1.0",
            "model.n1=100.0",
            "model.n2=1.0",
            "model.chi=0.8",
            "initial.c0=0.2",
        ]);
        let s = parse(&no_level, "fh", &fh).unwrap();
        assert!(
            (s.output.interface_level - 0.254).abs() < 2e-3,
            "{}",
            s.output.interface_level
        );
        let given = VALIDATION_SCENE.replace("[output]", "[output]\ninterface_level = 0.5");
        let s = parse(&given, "fh", &fh).unwrap();
        assert_eq!(s.output.interface_level, 0.5, "a given level is kept");
        // 0.5 lies between the phases; 0.6 above the rich one, where no interface passes.
        assert!(s.warnings().is_empty(), "{:?}", s.warnings());
        assert!(parse(&no_level, "fh", &fh).unwrap().warnings().is_empty());
        let above = given.replace("interface_level = 0.5", "interface_level = 0.6");
        let w = parse(&above, "fh", &fh).unwrap().warnings().join("\n");
        assert!(
            w.contains("`output.interface_level` = 0.6") && w.contains("(1.654e-5, 0.5084)"),
            "{w}"
        );
        assert!(parse(&above, "v", &[]).unwrap().warnings().is_empty());
    }

    /// A hand-written `[time]` with only `t_end` gets the shipped scenes' scheme: auto, adaptive
    /// steps of order 2, tol 5e-6, first step 0.01; the explicit scheme still needs its step.
    #[test]
    fn a_time_table_with_only_t_end_gets_the_shipped_defaults() {
        let text = |time: &str| {
            let start = VALIDATION_SCENE.find("[time]").unwrap();
            let end = VALIDATION_SCENE.find("[output]").unwrap();
            format!(
                "{}[time]\n{time}\n\n{}",
                &VALIDATION_SCENE[..start],
                &VALIDATION_SCENE[end..]
            )
        };
        let l = parse_in(&text("t_end = 30000.0"), "hand", None, &[]).unwrap();
        assert!(l.notes.is_empty(), "{:?}", l.notes);
        let want = SemiImplicitConfig {
            step: StepControl {
                order: 2,
                adaptive: true,
                dt: None,
                tol: 5e-6,
                dt_min: 1e-8,
                dt_max: f64::INFINITY,
                dt_initial: Some(0.01),
            },
            stabilization: None,
        };
        assert_eq!(l.scene.time.scheme, Scheme::Auto(want.clone()));
        // The shipped scene is that with its own t_end.
        assert_eq!(loaded(&[]).scene.time.scheme, Scheme::Auto(want));
        // So is every implicit scheme: convex splitting, adaptive by default too.
        let cs = parse(
            &text("t_end = 30000.0\nscheme = \"convex_splitting\""),
            "cs",
            &[],
        )
        .unwrap();
        let Scheme::ConvexSplitting(step) = &cs.time.scheme else {
            panic!("{:?}", cs.time.scheme)
        };
        assert!(step.adaptive && step.dt_initial == Some(0.01) && step.order == 2);
        // A given dt is the first adaptive step, with a note saying how to fix it instead.
        let l = parse_in(&text("t_end = 30000.0\ndt = 0.05"), "dt", None, &[]).unwrap();
        let Scheme::Auto(s) = &l.scene.time.scheme else {
            panic!()
        };
        assert!(s.step.adaptive && s.step.dt_initial == Some(0.05), "{s:?}");
        assert!(
            l.notes.len() == 1
                && l.notes[0].contains("`time.dt` (line")
                && l.notes[0].contains("time.adaptive = false"),
            "{:?}",
            l.notes
        );
        // The record runs the same scene without notes.
        let again = parse_in(&l.scene.to_toml().unwrap(), "recorded", None, &[]).unwrap();
        assert!(again.notes.is_empty(), "{:?}", again.notes);
        assert_eq!(again.scene, l.scene);
        let m = match parse(&text("t_end = 30000.0\nscheme = \"explicit\""), "e", &[]) {
            Err(Error::BadInput(m)) => m,
            other => panic!("{other:?}"),
        };
        assert!(
            m.contains("`time.dt` is required") && m.contains("explicit"),
            "{m}"
        );
        let m = match parse(&text("t_end = 30000.0\nadaptive = false"), "f", &[]) {
            Err(Error::BadInput(m)) => m,
            other => panic!("{other:?}"),
        };
        assert!(
            m.contains("`time.dt` is required") && m.contains("adaptive = false"),
            "{m}"
        );
    }

    /// No key of a shipped scene restates its default: leaving any one out changes the scene
    /// (or is refused, for a required key).
    #[test]
    fn shipped_scenes_leave_out_what_restates_a_default() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        for e in std::fs::read_dir(&root).unwrap() {
            let p = e.unwrap().path();
            let text = std::fs::read_to_string(&p).unwrap();
            let origin = p.display().to_string();
            let scene = parse_in(&text, &origin, Some(&root), &[]).unwrap().scene;
            let doc: Table = toml::from_str(&text).unwrap();
            for (section, v) in &doc {
                let Some(t) = v.as_table() else { continue };
                for key in t.keys() {
                    let mut d = doc.clone();
                    d[section].as_table_mut().unwrap().remove(key);
                    let without = toml::to_string(&d).unwrap();
                    if let Ok(l) = parse_in(&without, &origin, Some(&root), &[]) {
                        assert_ne!(
                            l.scene, scene,
                            "{origin}: `{section}.{key}` restates its default"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn initial_paths_follow_where_they_were_written() {
        let text = VALIDATION_SCENE.replace(
            "kind = \"uniform_noise\"\nc0 = 0.4",
            "kind = \"file\"\npath = \"ic.csv\"",
        );
        let l = parse_in(&text, "s.toml", Some(Path::new("/data/scenes")), &[]).unwrap();
        let InitialConfig::File(f) = &l.scene.initial else {
            panic!("{:?}", l.scene.initial)
        };
        assert_eq!(f.path, Path::new("/data/scenes/ic.csv"));
        let joined = l.notes.join("\n");
        assert!(
            joined.contains("initial.amplitude") && joined.contains("initial.seed"),
            "{joined}"
        );
        let l = parse_in(
            &text,
            "s.toml",
            Some(Path::new("/data/scenes")),
            &set(&["initial.path=x/ic.csv"]),
        )
        .unwrap();
        let InitialConfig::File(f) = &l.scene.initial else {
            panic!()
        };
        assert_eq!(f.path, std::env::current_dir().unwrap().join("x/ic.csv"));
    }

    fn layered(layers: &str) -> Result<SceneConfig> {
        let text = VALIDATION_SCENE
            .replace("kind = \"uniform_noise\"\nc0 = 0.4", "kind = \"layers\"")
            .replace("seed = 1", &format!("seed = 1\nlayers = {layers}"));
        parse(&text, "layers", &[])
    }

    #[test]
    fn layers_must_tile_the_height_from_the_bottom_up() {
        let ok = layered("[{ y_max = 50.0, c0 = 0.4 }, { c0 = 0.01 }]").unwrap();
        let again = parse(&ok.to_toml().unwrap(), "resolved", &[]).unwrap();
        assert_eq!(again.initial, ok.initial);
        let InitialConfig::Layers(l) = &ok.initial else {
            panic!()
        };
        assert_eq!(l.layers.len(), 2);
        let msg = |l: &str| match layered(l) {
            Err(Error::BadInput(m)) => m,
            other => panic!("{l}: expected a refusal, got {other:?}"),
        };
        assert!(msg("[]").contains("initial.layers"));
        assert!(msg("[{ y_max = 50.0, c0 = 0.4 }]").contains("layers[0].y_max"));
        assert!(msg("[{ c0 = 0.4 }, { c0 = 0.01 }]").contains("layers[0].y_max"));
        assert!(msg("[{ y_max = 150.0, c0 = 0.4 }, { c0 = 0.01 }]").contains("top of the box"));
        assert!(
            msg("[{ y_max = 60.0, c0 = 0.4 }, { y_max = 40.0, c0 = 0.3 }, { c0 = 0.01 }]")
                .contains("layers[1].y_max")
        );
        assert!(msg("[{ y_max = 50.0, c0 = 0.4 }, { c0 = 0.0001 }]").contains("layers[1].c0"));
        assert!(msg("[{ y_max = 50.0, c0 = nan }, { c0 = 0.01 }]").contains("layers[0].c0"));
        assert!(msg("[{ y_max = 50.0, c1 = 0.4 }, { c0 = 0.01 }]").contains("c1"));
        // A band's own amplitude, checked against its own c0.
        assert!(layered("[{ y_max = 50.0, c0 = 0.4, amplitude = 0.05 }, { c0 = 0.01 }]").is_ok());
        assert!(
            msg("[{ y_max = 50.0, c0 = 0.4 }, { c0 = 0.01, amplitude = 0.02 }]")
                .contains("layers[1].c0")
        );
        assert!(
            msg("[{ y_max = 50.0, c0 = 0.4, amplitude = -1.0 }, { c0 = 0.01 }]")
                .contains("layers[0].amplitude")
        );
    }

    #[test]
    fn unknown_key_in_text_names_line() {
        let text = VALIDATION_SCENE.replace("[model]", "[model]\nomgea = 1.0");
        match parse(&text, "f.toml", &[]) {
            Err(Error::BadInput(m)) => assert!(m.contains("omgea") && m.contains("line 14"), "{m}"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn resolved_scenes_round_trip() {
        for text in [VALIDATION_SCENE, MEMBRANE_SCENE] {
            let s = parse(text, "v", &[]).unwrap();
            let again = parse_in(&s.to_toml().unwrap(), "resolved", None, &[]).unwrap();
            assert!(again.notes.is_empty(), "{:?}", again.notes);
            assert_eq!(s, again.scene);
        }
    }

    #[test]
    fn mobility_forms_round_trip_through_the_recorded_scene() {
        for (set, expected) in [
            ("model.mobility=0.5", Mobility::Constant(0.5)),
            (
                "model.mobility={ kind = \"constant\", value = 2 }",
                Mobility::Constant(2.0),
            ),
            (
                "model.mobility={ kind = \"degenerate\", m0 = 1.5 }",
                Mobility::Degenerate { m0: 1.5 },
            ),
        ] {
            let l = loaded(&[set]);
            assert!(l.notes.is_empty(), "{set}: {:?}", l.notes);
            let ModelConfig::Binary(m) = &l.scene.model else {
                panic!("{set}: {:?}", l.scene.model)
            };
            assert_eq!(m.mobility, expected, "{set}");
            let toml = l.scene.to_toml().unwrap();
            let again = parse_in(&toml, "recorded", None, &[]).unwrap();
            assert!(again.notes.is_empty(), "{:?}", again.notes);
            assert_eq!(again.scene, l.scene, "{set}: {toml}");
        }
        let m = err(&["model.mobility={ kind = \"degenerate\", m0 = 1.0, value = 1.0 }"]);
        assert!(
            m.contains("model.mobility.value") && m.contains("kind, m0"),
            "{m}"
        );
        let m = err(&["model.mobility=true"]);
        assert!(
            m.contains("model.mobility") && m.contains("degenerate"),
            "{m}"
        );
        let m = err(&[
            "model.mobility={ kind = \"degenerate\", m0 = 1.0 }",
            "model.free_energy=double_well",
            "model.rho_s=1",
            "model.c_alpha=-1",
            "model.c_beta=1",
        ]);
        assert!(m.contains("model.mobility") && m.contains("c_alpha"), "{m}");
    }

    /// Every shipped scene and every recorded config.toml still parses.
    #[test]
    fn shipped_and_recorded_scenes_parse() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let mut files: Vec<PathBuf> = std::fs::read_dir(root.join("configs"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        let mut stack = vec![root.join("results")];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.file_name().is_some_and(|n| n == "config.toml") {
                    files.push(p);
                }
            }
        }
        assert!(files.len() >= 15, "{files:?}");
        for f in files {
            load(Some(&f), &[]).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        }
    }

    /// The [model] and [initial] sections of a recorded binary run (results/membrane/config.toml)
    /// come out of the resolved scene byte for byte: the ternary variants leave the binary
    /// records as they were.
    #[test]
    fn binary_model_and_initial_records_are_unchanged() {
        let toml = parse(MEMBRANE_SCENE, "m", &[]).unwrap().to_toml().unwrap();
        let recorded = "[model]\nfree_energy = \"regular_solution\"\nomega = 1.0\nkbt = 0.21\nkappa = 2.0\nmobility = 1.0\n\n[initial]\nkind = \"layers\"\namplitude = 0.0005\nseed = 1\n\n[[initial.layers]]\ny_max = 150.0\nc0 = 0.4\n\n[[initial.layers]]\nc0 = 0.01\n\n[time]";
        assert!(toml.contains(recorded), "{toml}");
    }

    #[test]
    fn the_ternary_scene_parses_and_round_trips() {
        let l = parse_in(TERNARY_SCENE, "t.toml", None, &[]).unwrap();
        assert!(l.notes.is_empty(), "{:?}", l.notes);
        let ModelConfig::Ternary(m) = &l.scene.model else {
            panic!("{:?}", l.scene.model)
        };
        assert_eq!(m.free_energy.chi_pn, 1.5);
        assert_eq!(m.mobility, TernaryMobility::Scalar(1.0));
        assert_eq!(
            l.scene.initial,
            InitialConfig::TernaryUniformNoise(TernaryUniformNoise {
                phi: [0.2, 0.4],
                amplitude: 5e-4,
                seed: 1
            })
        );
        assert!(l.scene.model.free_energy().is_none());
        let no_mobility = TERNARY_SCENE.replace("mobility = 1.0\n", "");
        for (text, sets, expected) in [
            (TERNARY_SCENE, vec![], TernaryMobility::Scalar(1.0)),
            (
                TERNARY_SCENE,
                vec!["model.mobility=[[1.0, 0.5], [0.5, 2.0]]"],
                TernaryMobility::Matrix([[1.0, 0.5], [0.5, 2.0]]),
            ),
            (
                no_mobility.as_str(),
                vec!["model.mobility_p=0.1", "model.mobility_n=1"],
                TernaryMobility::Composition { m_p: 0.1, m_n: 1.0 },
            ),
            (
                TERNARY_SCENE,
                vec![
                    "initial.kind=layers",
                    "initial.layers=[{ y_max = 40.0, phi = [0.2, 1e-3] }, { phi = [1e-3, 0.98] }]",
                ],
                TernaryMobility::Scalar(1.0),
            ),
        ] {
            let scene = parse(text, "t", &set(&sets)).unwrap();
            assert_eq!(
                scene.model.ternary().unwrap().mobility,
                expected,
                "{sets:?}"
            );
            let toml = scene.to_toml().unwrap();
            let again = parse_in(&toml, "recorded", None, &[]).unwrap();
            assert!(again.notes.is_empty(), "{:?}", again.notes);
            assert_eq!(again.scene, scene, "{toml}");
        }
    }

    #[test]
    fn the_composition_dependent_mobility_is_symmetric_positive_semi_definite() {
        let m = TernaryMobility::Composition {
            m_p: 0.05,
            m_n: 1.0,
        };
        for phi in [[0.2, 0.4], [1e-6, 0.5], [0.9, 0.05], [0.3, 1e-9]] {
            let c = crate::model::Composition::from_pn(phi);
            let a = m.at(&c);
            assert_eq!(a[0][1], a[1][0]);
            let ev = crate::model::symmetric_eigenvalues(a);
            assert!(ev[0] >= -1e-15 && ev[1] > 0.0, "{phi:?}: {ev:?}");
            // The three-component matrix's rows sum to zero: J_S = −J_P − J_N. Its (P, N) block
            // written out: M_aa = m_a φ_a (1 − m_a φ_a / Σ), M_PN = −m_P φ_P m_N φ_N / Σ.
            let total = 0.05 * c.p + c.s + c.n;
            assert!((a[0][0] - 0.05 * c.p * (1.0 - 0.05 * c.p / total)).abs() < 1e-15);
            assert!((a[0][1] + 0.05 * c.p * c.n / total).abs() < 1e-15);
        }
        // A slow polymer: M_PP ≈ m_P φ_P, within the 1.2 % that m_P φ_P / Σ takes off.
        let a = m.at(&crate::model::Composition::from_pn([0.2, 0.4]));
        assert!((a[0][0] - 0.05 * 0.2).abs() < 0.015 * 0.01, "{a:?}");
    }

    #[test]
    fn bad_ternary_values_name_their_key() {
        let e = |o: &[&str]| match parse(TERNARY_SCENE, "t", &set(o)) {
            Err(Error::BadInput(m)) => m,
            other => panic!("expected bad input for {o:?}, got {other:?}"),
        };
        assert!(e(&["initial.phi=[0.6, 0.4]"]).contains("initial.phi"));
        assert!(e(&["initial.phi=[0.2]"]).contains("two fractions"));
        assert!(e(&["model.n_s=0"]).contains("model.n_s"));
        assert!(e(&["model.kappa_n=-1"]).contains("model.kappa_n"));
        assert!(e(&["model.mobility=[[0.0, 0.0], [0.0, 0.0]]"]).contains("not zero"));
        let m = e(&["model.bogus=1"]);
        assert!(
            m.contains("chi_ps") && m.contains("kappa_p") && !m.contains("omega"),
            "{m}"
        );
        let m = e(&[
            "initial.layers=[{ phi = [0.2, 0.1] }, { phi = [0.1, 0.8] }]",
            "initial.kind=layers",
        ]);
        assert!(m.contains("initial.layers[0].y_max"), "{m}");
        // Negative χ is allowed.
        parse(
            TERNARY_SCENE,
            "t",
            &set(&["model.chi_ps=-0.5", "model.chi_sn=-0.1"]),
        )
        .unwrap();
    }
}
