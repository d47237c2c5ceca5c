//! Property tests: whatever a game passes in and whatever it does to its surfaces through the
//! public API, nothing panics; bad input is refused with an error that names the problem, and
//! every surface ends either running with a finite state or stopped with a reason.
//!
//! Case counts: `PROPTEST_CASES` overrides the defaults below (see the README).

use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::model::{EquilibriumSolver, Kernel, Scheme, Substeps, Substrate};
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::{LatticeError, ValueRange};
use proptest::prelude::*;

/// Every name [`SimParams::validate`] may blame.
const FIELDS: [&str; 18] = [
    "alpha",
    "damping",
    "shrink_rate",
    "dt",
    "stiffness.min",
    "stiffness.max",
    "breaking_strain.min",
    "breaking_strain.max",
    "mass",
    "scheme.damping_per_second",
    "scheme.tolerance",
    "substeps",
    "relaxation_budget",
    "seed",
    "substrate.stiffness",
    "substrate.slip_force",
    "substrate.detach_distance",
    "solver.radius",
];

/// Any f32 a game might pass: ordinary values, edge values and garbage.
fn any_value() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => 0.0f32..2.0,
        1 => Just(0.0f32),
        1 => Just(-1.0f32),
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => Just(f32::MAX),
        1 => Just(f32::MIN_POSITIVE),
        1 => Just(1e30f32),
        1 => -1e6f32..1e6,
    ]
}

fn any_scheme() -> impl Strategy<Value = Scheme> {
    prop_oneof![
        Just(Scheme::Original),
        any_value().prop_map(|d| Scheme::Exact {
            damping_per_second: d
        }),
        any_value().prop_map(|t| Scheme::Quasistatic { tolerance: t }),
    ]
}

fn any_substeps() -> impl Strategy<Value = Substeps> {
    prop_oneof![
        Just(Substeps::Auto),
        (0u32..8).prop_map(Substeps::Fixed),
        prop_oneof![Just(1024u32), Just(1025), Just(u32::MAX)].prop_map(Substeps::Fixed),
    ]
}

fn any_solver() -> impl Strategy<Value = EquilibriumSolver> {
    prop_oneof![
        Just(EquilibriumSolver::Global),
        prop_oneof![0u32..4, Just(1024), Just(1025), Just(u32::MAX)]
            .prop_map(|radius| EquilibriumSolver::Local { radius }),
    ]
}

prop_compose! {
    fn any_params()(
        v in proptest::collection::vec(any_value(), 10),
        seed in any::<u64>(),
        scheme in any_scheme(),
        substeps in any_substeps(),
        plain in any::<bool>(),
        budget in 0u32..4,
        solver in any_solver(),
    ) -> SimParams {
        SimParams {
            alpha: v[0],
            damping: v[1],
            shrink_rate: v[2],
            dt: v[3],
            stiffness: ValueRange::new(v[4], v[5]),
            breaking_strain: ValueRange::new(v[6], v[7]),
            mass: v[8],
            seed,
            scheme,
            substeps,
            kernel: if plain { Kernel::Plain } else { Kernel::Fast },
            relaxation_budget: budget,
            substrate: Substrate {
                stiffness: v[9],
                slip_force: if plain { 1.0 } else { f32::INFINITY },
                detach_distance: f32::INFINITY,
            },
            solver,
        }
    }
}

/// The documented ranges, written out independently of `validate`.
fn within_documented_ranges(p: &SimParams) -> bool {
    let finite = [
        p.alpha,
        p.damping,
        p.shrink_rate,
        p.dt,
        p.stiffness.min,
        p.stiffness.max,
        p.breaking_strain.min,
        p.breaking_strain.max,
        p.mass,
    ]
    .iter()
    .all(|v| v.is_finite());
    let scheme = match p.scheme {
        Scheme::Original => true,
        Scheme::Exact { damping_per_second } => {
            damping_per_second.is_finite() && damping_per_second >= 0.0
        }
        Scheme::Quasistatic { tolerance } => tolerance.is_finite() && tolerance > 0.0,
    };
    let substeps = match p.substeps {
        Substeps::Auto => true,
        Substeps::Fixed(n) => (1..=1024).contains(&n),
    };
    let ks = p.substrate.stiffness;
    let substrate = ks.is_finite() && ks >= 0.0;
    let solver = match p.solver {
        EquilibriumSolver::Global => true,
        EquilibriumSolver::Local { radius } => (1..=1024).contains(&radius),
    };
    finite
        && p.alpha > 0.0
        && p.alpha <= 1.0
        && p.damping > 0.0
        && p.damping <= 1.0
        && p.shrink_rate >= 0.0
        && p.dt > 0.0
        && p.stiffness.min > 0.0
        && p.stiffness.max >= p.stiffness.min
        && p.breaking_strain.min >= 0.0
        && p.breaking_strain.max >= p.breaking_strain.min
        && p.mass > 0.0
        && scheme
        && substeps
        && substrate
        && solver
        && p.relaxation_budget >= 1
}

fn cases(default: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(default);
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(cases(512))]

    /// Parameters are accepted exactly when they are in their documented ranges, and a refusal
    /// names the field and its allowed range.
    #[test]
    fn parameters_build_or_name_the_field(params in any_params()) {
        let lattice = Lattice::grid(4, 4).build().unwrap();
        match MudSurface::new(lattice.clone(), params.clone()) {
            Ok(_) => prop_assert!(within_documented_ranges(&params), "{params:?}"),
            Err(SurfaceError::Params(e)) => {
                prop_assert!(!within_documented_ranges(&params), "{params:?} refused: {e}");
                prop_assert!(FIELDS.contains(&e.field), "{}", e.field);
                let message = e.to_string();
                prop_assert!(message.contains(e.field) && message.contains(e.allowed));
            }
            Err(other) => prop_assert!(false, "unexpected {other}"),
        }
        prop_assert_eq!(
            bevy_mudcrack::Surface::new(lattice, params.clone()).is_ok(),
            within_documented_ranges(&params)
        );
    }

    /// Grids of any size, spacing and mask build or say why not; built ones have the counts the
    /// docs give.
    #[test]
    fn grids_build_or_say_why(
        w in 0usize..40,
        h in 0usize..40,
        spacing in any_value(),
        mask in proptest::option::of(proptest::collection::vec(any::<bool>(), 0..1700)),
        rim in any::<bool>(),
    ) {
        let fixed = match mask {
            Some(m) => FixedPoints::Mask(m),
            None if rim => FixedPoints::Rim,
            None => FixedPoints::None,
        };
        let mask_len = match &fixed {
            FixedPoints::Mask(m) => Some(m.len()),
            _ => None,
        };
        match Lattice::grid(w, h).spacing(spacing).fixed(fixed).build() {
            Ok(lattice) => {
                prop_assert!(w > 0 && h > 0 && spacing.is_finite() && spacing > 0.0);
                prop_assert!(mask_len.is_none_or(|m| m == w * h));
                prop_assert_eq!(lattice.point_count(), w * h);
                prop_assert_eq!(
                    Some(lattice.spring_count()),
                    Lattice::grid_spring_count(w, h)
                );
            }
            Err(LatticeError::EmptyGrid { .. }) => prop_assert!(w == 0 || h == 0),
            Err(LatticeError::BadSpacing(s)) => {
                prop_assert!(!(s.is_finite() && s > 0.0) || s.to_bits() == spacing.to_bits())
            }
            Err(LatticeError::MaskLength { got, expected }) => {
                prop_assert_eq!(Some(got), mask_len);
                prop_assert_eq!(expected, w * h);
            }
            Err(other) => prop_assert!(false, "unexpected {other:?}"),
        }
    }

    /// Custom meshes with any points, flags and springs build or name the problem; built ones
    /// step without panicking.
    #[test]
    fn custom_meshes_build_or_name_the_problem(
        // Mostly finite points, one flag per point and springs between them, so that every
        // check is reached, not only the first ones.
        points in proptest::collection::vec(
            prop_oneof![9 => (-2.0f32..2.0, -2.0f32..2.0), 1 => (any_value(), any_value())],
            0..12,
        ),
        flags in proptest::collection::vec(any::<bool>(), 0..14),
        flags_fit in proptest::bool::weighted(0.9),
        springs in proptest::collection::vec((0u32..14, 0u32..14), 0..24),
        triangles in proptest::collection::vec((0u32..14, 0u32..14, 0u32..14), 0..4),
    ) {
        let positions: Vec<Vec2> = points.iter().map(|&(x, y)| Vec2::new(x, y)).collect();
        let mut flags = flags;
        if flags_fit {
            flags.resize(positions.len(), false);
        }
        // Point indices up to the point count: in range but for one value in n + 1.
        let within = |i: u32| i % (positions.len() as u32 + 1);
        let springs: Vec<[u32; 2]> = springs.iter().map(|&(a, b)| [within(a), within(b)]).collect();
        let triangles: Vec<[u32; 3]> =
            triangles.iter().map(|&(a, b, c)| [within(a), within(b), within(c)]).collect();
        match Lattice::from_parts(positions.clone(), flags.clone(), springs.clone(), triangles.clone()) {
            Ok(lattice) => {
                prop_assert_eq!(flags.len(), positions.len());
                prop_assert!(positions.iter().all(|p| p.is_finite()));
                prop_assert!(springs.iter().all(|&[a, b]| a != b && (b as usize) < positions.len()
                    && (a as usize) < positions.len()));
                let mut surface = bevy_mudcrack::Surface::new(lattice, SimParams::default()).unwrap();
                surface.run(20);
                for _ in 0..5 {
                    let _ = surface.try_step();
                }
                let state_ok = surface.points().positions.iter().all(|p| p.is_finite())
                    || surface.divergence().is_some();
                prop_assert!(state_ok);
            }
            Err(e) => check_mesh_error(&e, &positions, &flags, &springs, &triangles)?,
        }
    }
}

/// `e` is one of the errors [`Lattice::from_parts`] gives for a custom mesh, and what it names
/// is wrong with the input: the checks come in the order the docs give (one flag per point,
/// finite and distinct points, then spring by spring, then the triangles), so each error
/// also finds the earlier checks passed.
fn check_mesh_error(
    e: &LatticeError,
    positions: &[Vec2],
    flags: &[bool],
    springs: &[[u32; 2]],
    triangles: &[[u32; 3]],
) -> Result<(), TestCaseError> {
    let n = positions.len();
    let flags_fine = flags.len() == n;
    let points_fine = flags_fine && positions.iter().all(|p| p.is_finite());
    let in_range = |&[a, b]: &[u32; 2]| (a as usize) < n && (b as usize) < n;
    let same_pair = |s: [u32; 2], t: [u32; 2]| s == t || s == [t[1], t[0]];
    // Springs before `spring` passed their checks.
    let springs_fine_before = |spring: usize| {
        springs[..spring].iter().enumerate().all(|(i, s)| {
            in_range(s) && s[0] != s[1] && !springs[..i].iter().any(|&t| same_pair(*s, t))
        })
    };
    match *e {
        LatticeError::MaskLength { got, expected } => {
            prop_assert_eq!((got, expected), (flags.len(), n));
            prop_assert_ne!(got, expected);
        }
        LatticeError::NonFinitePoint { point } => {
            prop_assert!(flags_fine);
            prop_assert!(!positions[point].is_finite());
            prop_assert!(positions[..point].iter().all(|p| p.is_finite()));
        }
        LatticeError::CoincidentPoints { a, b } => {
            prop_assert!(points_fine && a < b && b < n);
            prop_assert_eq!(positions[a], positions[b]);
        }
        LatticeError::IndexOutOfRange {
            spring,
            point,
            points,
        } => {
            prop_assert!(points_fine && springs_fine_before(spring));
            prop_assert_eq!(points, n);
            prop_assert!(springs[spring].contains(&point) && point as usize >= n);
        }
        LatticeError::SelfSpring { spring, point } => {
            prop_assert!(points_fine && springs_fine_before(spring));
            prop_assert_eq!(springs[spring], [point, point]);
        }
        LatticeError::DuplicateSpring { first, second } => {
            prop_assert!(points_fine && springs_fine_before(second) && first < second);
            prop_assert!(in_range(&springs[second]));
            prop_assert!(same_pair(springs[first], springs[second]));
        }
        LatticeError::BadTriangle { triangle } => {
            prop_assert!(points_fine && springs_fine_before(springs.len()));
            let t = triangles[triangle];
            let has_spring = |a: u32, b: u32| springs.iter().any(|&s| same_pair(s, [a, b]));
            prop_assert!(
                !(has_spring(t[0], t[1]) && has_spring(t[1], t[2]) && has_spring(t[2], t[0])),
                "triangle {triangle} {t:?} has its three springs"
            );
        }
        // Distinct finite points give every spring a length; the memory limit and 32-bit
        // indices are far off for a dozen points.
        ref other => prop_assert!(false, "unexpected {other:?}"),
    }
    Ok(())
}

/// One thing a game does in a frame.
#[derive(Clone, Debug)]
enum Op {
    Spawn {
        w: usize,
        h: usize,
        params: SimParams,
    },
    Despawn(usize),
    Pause(usize),
    Resume(usize),
    StepOnce(usize),
    Reset(usize, Option<u64>),
    SetParams(usize, SimParams),
    NewSurface {
        at: usize,
        w: usize,
        h: usize,
    },
    Remove {
        at: usize,
        which: u8,
    },
    ReplaceWithDefault {
        at: usize,
        which: u8,
    },
    MovePoint {
        at: usize,
        point: usize,
        to: (f32, f32),
    },
    SetVelocity {
        at: usize,
        point: usize,
        to: (f32, f32),
    },
    SetRest {
        at: usize,
        spring: usize,
        to: f32,
    },
    SetStiffness {
        at: usize,
        spring: usize,
        to: f32,
    },
    Fix {
        at: usize,
        point: usize,
        fixed: bool,
    },
    Kill {
        at: usize,
        spring: usize,
    },
    Run(u64),
}

/// Parameters from calm to stiff and unstable: Δt up to 50× the stable step, every scheme.
fn sweep_params() -> impl Strategy<Value = SimParams> {
    (
        prop_oneof![Just(1.0f32), Just(100.0), Just(1e4), 0.1f32..1e5],
        prop_oneof![Just(0.4f32), Just(0.05), 0.001f32..2.0],
        0.3f32..1.0,
        0.5f32..1.0,
        prop_oneof![Just(0.005f32), Just(0.1), 0.0f32..8.0],
        any::<u64>(),
        prop_oneof![
            3 => Just(Scheme::Original),
            1 => Just(Scheme::Exact { damping_per_second: 2.0 }),
            1 => Just(Scheme::Quasistatic { tolerance: 1e-4 }),
        ],
        prop_oneof![
            3 => Just(Substeps::Fixed(1)),
            1 => Just(Substeps::Auto),
            1 => (2u32..6).prop_map(Substeps::Fixed),
        ],
        any::<bool>(),
    )
        .prop_map(
            |(k, dt, alpha, damping, s, seed, scheme, substeps, plain)| SimParams {
                stiffness: ValueRange::new(k * 0.5, k),
                dt,
                alpha,
                damping,
                shrink_rate: s,
                seed,
                scheme,
                substeps,
                kernel: if plain { Kernel::Plain } else { Kernel::Fast },
                relaxation_budget: 4,
                ..SimParams::default()
            },
        )
}

fn any_op() -> impl Strategy<Value = Op> {
    let at = 0usize..6;
    let garbage = || prop_oneof![any_value(), Just(f32::NAN), Just(1e20f32)];
    prop_oneof![
        3 => (2usize..20, 2usize..20, sweep_params())
            .prop_map(|(w, h, params)| Op::Spawn { w, h, params }),
        1 => at.clone().prop_map(Op::Despawn),
        1 => at.clone().prop_map(Op::Pause),
        1 => at.clone().prop_map(Op::Resume),
        1 => at.clone().prop_map(Op::StepOnce),
        1 => (at.clone(), proptest::option::of(any::<u64>())).prop_map(|(a, s)| Op::Reset(a, s)),
        2 => (at.clone(), sweep_params()).prop_map(|(a, p)| Op::SetParams(a, p)),
        1 => (at.clone(), prop_oneof![any_params(), sweep_params()])
            .prop_map(|(a, p)| Op::SetParams(a, p)),
        1 => (at.clone(), 1usize..12, 1usize..12).prop_map(|(at, w, h)| Op::NewSurface { at, w, h }),
        1 => (at.clone(), 0u8..7).prop_map(|(at, which)| Op::Remove { at, which }),
        1 => (at.clone(), 0u8..3).prop_map(|(at, which)| Op::ReplaceWithDefault { at, which }),
        1 => (at.clone(), 0usize..400, (garbage(), garbage()))
            .prop_map(|(at, point, to)| Op::MovePoint { at, point, to }),
        1 => (at.clone(), 0usize..400, (garbage(), garbage()))
            .prop_map(|(at, point, to)| Op::SetVelocity { at, point, to }),
        1 => (at.clone(), 0usize..1200, garbage())
            .prop_map(|(at, spring, to)| Op::SetRest { at, spring, to }),
        1 => (at.clone(), 0usize..1200, garbage())
            .prop_map(|(at, spring, to)| Op::SetStiffness { at, spring, to }),
        1 => (at.clone(), 0usize..400, any::<bool>())
            .prop_map(|(at, point, fixed)| Op::Fix { at, point, fixed }),
        1 => (at.clone(), 0usize..1200).prop_map(|(at, spring)| Op::Kill { at, spring }),
        4 => (1u64..12).prop_map(Op::Run),
    ]
}

/// Applies `op`; indices that point at nothing are ignored, as a game's own bounds checks
/// would (slice indices past the end would panic in the game's code, not the plugin's).
fn apply(app: &mut App, surfaces: &mut Vec<Entity>, op: Op) {
    let pick = |surfaces: &Vec<Entity>, i: usize| {
        (!surfaces.is_empty()).then(|| surfaces[i % surfaces.len()])
    };
    let world = app.world_mut();
    match op {
        Op::Spawn { w, h, params } => {
            let lattice = Lattice::grid(w, h).build().unwrap();
            if let Ok(surface) = MudSurface::new(lattice, params) {
                surfaces.push(world.spawn(surface).id());
            }
        }
        Op::Despawn(i) => {
            if !surfaces.is_empty() {
                let e = surfaces.remove(i % surfaces.len());
                world.despawn(e);
            }
        }
        Op::Run(n) => run_fixed_steps(app, n),
        op => {
            let Some(e) = pick(surfaces, op_index(&op)) else {
                return;
            };
            let mut entity = world.entity_mut(e);
            match op {
                Op::Pause(_) => with(&mut entity, |c: &mut SurfaceControl| c.pause()),
                Op::Resume(_) => with(&mut entity, |c: &mut SurfaceControl| c.resume()),
                Op::StepOnce(_) => with(&mut entity, |c: &mut SurfaceControl| c.step_once()),
                Op::Reset(_, None) => with(&mut entity, |c: &mut SurfaceControl| c.reset()),
                Op::Reset(_, Some(s)) => {
                    with(&mut entity, |c: &mut SurfaceControl| c.reset_with_seed(s))
                }
                Op::SetParams(_, p) => with(&mut entity, |s: &mut MudSurface| {
                    let _ = s.set_params(p);
                }),
                Op::NewSurface { w, h, .. } => {
                    let lattice = Lattice::grid(w, h).build().unwrap();
                    entity.insert(MudSurface::new(lattice, SimParams::default()).unwrap());
                }
                Op::Remove { which, .. } => match which {
                    0 => drop(entity.remove::<SurfacePoints>()),
                    1 => drop(entity.remove::<SurfaceSprings>()),
                    2 => drop(entity.remove::<SurfaceClock>()),
                    3 => drop(entity.remove::<SurfaceControl>()),
                    4 => drop(entity.remove::<SurfaceHealth>()),
                    5 => drop(entity.remove::<bevy_mudcrack::SurfaceBreaks>()),
                    _ => drop(entity.remove::<bevy_mudcrack::plugin::SurfaceWorkspace>()),
                },
                Op::ReplaceWithDefault { which, .. } => match which {
                    0 => drop(entity.insert(SurfacePoints::default())),
                    1 => drop(entity.insert(SurfaceSprings::default())),
                    _ => drop(entity.insert(SurfaceHealth::default())),
                },
                Op::MovePoint { point, to, .. } => with(&mut entity, |p: &mut SurfacePoints| {
                    if let Some(x) = p.positions_mut().get_mut(point) {
                        *x = Vec2::new(to.0, to.1);
                    }
                }),
                Op::SetVelocity { point, to, .. } => with(&mut entity, |p: &mut SurfacePoints| {
                    if let Some(v) = p.velocities_mut().get_mut(point) {
                        *v = Vec2::new(to.0, to.1);
                    }
                }),
                Op::SetRest { spring, to, .. } => with(&mut entity, |s: &mut SurfaceSprings| {
                    if let Some(l) = s.rest_lengths_mut().get_mut(spring) {
                        *l = to;
                    }
                }),
                Op::SetStiffness { spring, to, .. } => {
                    with(&mut entity, |s: &mut SurfaceSprings| {
                        if let Some(k) = s.stiffness_mut().get_mut(spring) {
                            *k = to;
                        }
                    })
                }
                Op::Fix { point, fixed, .. } => with(&mut entity, |p: &mut SurfacePoints| {
                    if let Some(f) = p.fixed_mut().get_mut(point) {
                        *f = fixed;
                    }
                }),
                Op::Kill { spring, .. } => with(&mut entity, |s: &mut SurfaceSprings| {
                    let _ = s.kill(spring);
                }),
                Op::Spawn { .. } | Op::Despawn(_) | Op::Run(_) => unreachable!(),
            }
        }
    }
}

fn op_index(op: &Op) -> usize {
    match *op {
        Op::Pause(i) | Op::Resume(i) | Op::StepOnce(i) | Op::Reset(i, _) | Op::SetParams(i, _) => i,
        Op::NewSurface { at, .. }
        | Op::Remove { at, .. }
        | Op::ReplaceWithDefault { at, .. }
        | Op::MovePoint { at, .. }
        | Op::SetVelocity { at, .. }
        | Op::SetRest { at, .. }
        | Op::SetStiffness { at, .. }
        | Op::Fix { at, .. }
        | Op::Kill { at, .. } => at,
        Op::Spawn { .. } | Op::Despawn(_) | Op::Run(_) => 0,
    }
}

/// Runs `f` on component `C` of the entity, if it has one.
fn with<C: Component<Mutability = bevy::ecs::component::Mutable>>(
    entity: &mut EntityWorldMut,
    f: impl FnOnce(&mut C),
) {
    if let Some(mut c) = entity.get_mut::<C>() {
        f(&mut c);
    }
}

proptest! {
    #![proptest_config(cases(256))]

    /// Random sequences of game operations on a headless app never panic, and every surface
    /// ends running with a finite state or stopped with a reason.
    #[test]
    fn game_operations_never_panic(ops in proptest::collection::vec(any_op(), 1..24)) {
        let mut app = headless_app(MudPlugin::default());
        let mut surfaces = Vec::new();
        for op in ops {
            apply(&mut app, &mut surfaces, op);
        }
        // Every surface runs (a paused or sleeping one is not checked), for enough ticks for
        // every repair and stop to have happened.
        for &e in &surfaces {
            if let Some(mut control) = app.world_mut().get_mut::<SurfaceControl>(e) {
                control.resume();
            }
        }
        run_fixed_steps(&mut app, 3);
        for &e in &surfaces {
            let world = app.world();
            let health = world.get::<SurfaceHealth>(e).expect("state components are rebuilt");
            let points = world.get::<SurfacePoints>(e).unwrap();
            let surface = world.get::<MudSurface>(e).unwrap();
            match health.reason() {
                Some(reason) => prop_assert!(!reason.to_string().is_empty()),
                None => {
                    prop_assert_eq!(points.len(), surface.lattice().point_count());
                    // A fixed point's velocity is never read, so only free ones count.
                    let free_velocities = points
                        .velocities
                        .iter()
                        .zip(&points.fixed)
                        .filter(|(_, fixed)| !**fixed);
                    prop_assert!(
                        points.positions.iter().all(|p| p.is_finite())
                            && free_velocities.clone().all(|(v, _)| v.is_finite()),
                        "running with a non-finite state"
                    );
                    prop_assert!(points.kinetic_energy().is_finite());
                }
            }
        }
    }
}
