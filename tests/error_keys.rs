//! Bad input names its key (`Error::key`), for a library user to tell which parameter was
//! wrong without parsing the message; the message is the command line's, unchanged.

use pdesync::model::PhaseShifts;
use pdesync::sweep::SweepSpec;
use pdesync::{Amplitudes, Batch, Error, GainRange, Grid, Instance, Scenario};

fn key_of<T: std::fmt::Debug>(r: pdesync::Result<T>) -> (Option<String>, String) {
    let e = r.unwrap_err();
    assert!(e.is_input(), "{e:?} is not an input error");
    (e.key().map(str::to_string), e.to_string())
}

#[test]
fn grid_and_model_values_name_their_key() {
    let (k, m) = key_of(Grid::new(10, -1e-3, 1.0));
    assert_eq!(
        (k.as_deref(), m.as_str()),
        (Some("dt"), "dt must be > 0, got -0.001")
    );
    assert_eq!(key_of(Grid::new(2, 1e-3, 1.0)).0.as_deref(), Some("grid"));
    assert_eq!(key_of(Grid::new(10, 3e-3, 1.0)).0.as_deref(), Some("t-end"));
    let amps = Amplitudes {
        A: -1.0,
        ..Amplitudes::default()
    };
    assert_eq!(key_of(amps.validate()).0.as_deref(), Some("A"));
    let (k, m) = key_of(GainRange::Proven.check(2, 1.5, 1.0));
    assert_eq!(k.as_deref(), Some("gains"));
    assert!(m.starts_with("gain k3 = 1.5 is outside (0, l)"), "{m}");
    assert_eq!(key_of(Scenario::paper(1)).0.as_deref(), Some("agents"));
}

#[test]
fn a_bad_instance_of_a_batch_keeps_its_key_with_its_index() {
    let sc = Scenario::paper(5).unwrap();
    let good = Instance {
        gains: sc.gains.clone(),
        amplitudes: Amplitudes::default(),
        phases: PhaseShifts::default(),
        noise: Default::default(),
        inputs_scale: 1.0,
    };
    let mut bad = good.clone();
    bad.phases.q = f64::NAN;
    let grid = Grid::new(20, 1e-3, 0.1).unwrap();
    let (k, m) = key_of(Batch::new(sc, grid, vec![good, bad]));
    assert_eq!(k.as_deref(), Some("phase q"));
    assert_eq!(m, "instance 1: phase q must be finite, got NaN");
}

#[test]
fn sweep_spec_values_name_their_key() {
    let spec = |extra: &str| {
        SweepSpec::parse(
            &format!("scenario = \"paper\"\ngrid = 20\ndt = 1e-3\nt_end = 0.1\n{extra}"),
            &[],
            "spec.toml",
        )
        .and_then(|s| s.scenario())
    };
    assert_eq!(
        key_of(spec("instances = 0")).0.as_deref(),
        Some("instances")
    );
    let (k, m) = key_of(spec(
        "instances = 4\n[amplitudes]\nA = { dist = \"uniform\", low = 3, high = 1 }",
    ));
    assert_eq!(k.as_deref(), Some("amplitudes.A"));
    assert!(m.starts_with("amplitudes.A: "), "{m}");
}

#[test]
fn errors_that_are_not_about_a_value_have_no_key() {
    let e = Error::read(
        "missing.csv",
        std::io::Error::from(std::io::ErrorKind::NotFound),
    );
    assert_eq!((e.key(), e.is_input()), (None, false));
    assert_eq!(Error::input("no key").key(), None);
}
