//! Parameter validation: each bad field is rejected with a message that names it.

use bevy_mudcrack::{SimParams, ValueRange};

fn rejected(params: SimParams, field: &str) {
    let err = params.validate().expect_err(field);
    assert_eq!(err.field, field);
    let text = err.to_string();
    assert!(
        text.contains(field),
        "message {text:?} does not name {field}"
    );
    assert!(
        text.contains("must be"),
        "message {text:?} does not give the range"
    );
}

#[test]
fn defaults_are_valid() {
    SimParams::default().validate().unwrap();
}

#[test]
fn each_bad_field_is_named() {
    let d = SimParams::default;
    for alpha in [0.0, -0.1, 1.01, f32::NAN, f32::INFINITY] {
        rejected(SimParams { alpha, ..d() }, "alpha");
    }
    for damping in [0.0, 1.5, f32::NAN] {
        rejected(SimParams { damping, ..d() }, "damping");
    }
    for shrink_rate in [-1e-3, f32::INFINITY, f32::NAN] {
        rejected(SimParams { shrink_rate, ..d() }, "shrink_rate");
    }
    for dt in [0.0, -0.05, f32::NAN, f32::INFINITY] {
        rejected(SimParams { dt, ..d() }, "dt");
    }
    for mass in [0.0, -1.0, f32::NAN] {
        rejected(SimParams { mass, ..d() }, "mass");
    }
    rejected(
        SimParams {
            stiffness: ValueRange::new(0.0, 1.0),
            ..d()
        },
        "stiffness.min",
    );
    rejected(
        SimParams {
            stiffness: ValueRange::new(f32::NAN, 1.0),
            ..d()
        },
        "stiffness.min",
    );
    rejected(
        SimParams {
            stiffness: ValueRange::new(2.0, 1.0),
            ..d()
        },
        "stiffness.max",
    );
    rejected(
        SimParams {
            stiffness: ValueRange::new(1.0, f32::INFINITY),
            ..d()
        },
        "stiffness.max",
    );
    rejected(
        SimParams {
            breaking_strain: ValueRange::new(-0.1, 0.1),
            ..d()
        },
        "breaking_strain.min",
    );
    rejected(
        SimParams {
            breaking_strain: ValueRange::new(0.2, 0.1),
            ..d()
        },
        "breaking_strain.max",
    );
    rejected(
        SimParams {
            breaking_strain: ValueRange::new(0.0, f32::NAN),
            ..d()
        },
        "breaking_strain.max",
    );
}

#[test]
fn boundaries_are_allowed() {
    let ok = SimParams {
        alpha: 1.0,
        damping: 1.0,
        shrink_rate: 0.0,
        stiffness: ValueRange::constant(2.0),
        breaking_strain: ValueRange::constant(0.0),
        ..SimParams::default()
    };
    ok.validate().unwrap();
}

#[test]
fn scheme_and_substep_fields_are_validated() {
    use bevy_mudcrack::model::{Scheme, Substeps};
    let d = SimParams::default;
    for damping_per_second in [-0.1, f32::NAN, f32::INFINITY] {
        rejected(
            SimParams {
                scheme: Scheme::Exact { damping_per_second },
                ..d()
            },
            "scheme.damping_per_second",
        );
    }
    for tolerance in [0.0, -1e-6, f32::NAN, f32::INFINITY] {
        rejected(
            SimParams {
                scheme: Scheme::Quasistatic { tolerance },
                ..d()
            },
            "scheme.tolerance",
        );
    }
    rejected(
        SimParams {
            substeps: Substeps::Fixed(0),
            ..d()
        },
        "substeps",
    );
    for ok in [
        SimParams {
            scheme: Scheme::Exact {
                damping_per_second: 0.0,
            },
            substeps: Substeps::Auto,
            ..d()
        },
        SimParams {
            scheme: Scheme::Quasistatic { tolerance: 1e-9 },
            substeps: Substeps::Fixed(3),
            ..d()
        },
    ] {
        ok.validate().unwrap();
    }
}
