//! What reflection (the remote protocol, scenes, inspectors) sees of a surface that its fields
//! alone would not carry: the lattice of a [`MudSurface`](super::MudSurface), as a value that
//! reads and writes as JSON and is validated when it is read back.

use std::sync::Arc;

use bevy::math::Vec2;
use bevy::reflect::{Reflect, ReflectDeserialize, ReflectSerialize};
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::model::{FixedPoints, GridLayout, Lattice, LatticeError, default_max_lattice_bytes};

/// The lattice of a [`MudSurface`](super::MudSurface), shared with the surface's state (an
/// `Arc`: cloning it copies no arrays).
///
/// Through reflection it is one value that serialises to a description of the lattice: a grid
/// by its size, spacing, jitter and fixed points (`{"Grid": {...}}`), any other lattice by its
/// parts (`{"Mesh": {...}}`: points, fixed points, springs, triangles, and for a masked periodic
/// grid or a shape cut from a grid what keeps its period or its rows). Read back, the
/// description is validated as [`Lattice::grid`] and [`Lattice::from_parts`] validate theirs,
/// within [`default_max_lattice_bytes`], before anything is allocated for a grid: a description
/// that does not make a lattice is an error (the remote protocol answers with it), never a
/// panic.
#[derive(Clone, Debug, PartialEq, Reflect)]
#[reflect(opaque, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurfaceLattice(pub(crate) Arc<Lattice>);

impl std::ops::Deref for SurfaceLattice {
    type Target = Arc<Lattice>;
    fn deref(&self) -> &Arc<Lattice> {
        &self.0
    }
}

/// The JSON form of a lattice.
#[derive(Serialize, Deserialize)]
enum LatticeForm {
    /// A grid built by [`Lattice::grid`] (periodic or not), rebuilt from its recipe.
    Grid {
        width: u64,
        height: u64,
        spacing: f32,
        #[serde(default)]
        jitter: f32,
        #[serde(default)]
        jitter_seed: u64,
        #[serde(default)]
        periodic: bool,
        /// Indices of the fixed points.
        fixed: Vec<u32>,
    },
    /// Any other lattice, by its parts.
    Mesh {
        positions: Vec<[f32; 2]>,
        /// Indices of the fixed points.
        fixed: Vec<u32>,
        springs: Vec<[u32; 2]>,
        #[serde(default)]
        triangles: Vec<[u32; 3]>,
        /// A masked periodic grid's size and period.
        #[serde(default)]
        torus: Option<Torus>,
        /// A shape cut from a grid: the grid's size, each point's index in it and the springs'
        /// initial lengths (the grid's).
        #[serde(default)]
        cut: Option<Cut>,
    },
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Torus {
    size: [u64; 2],
    period: [f32; 2],
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Cut {
    size: [u64; 2],
    grid_points: Vec<u32>,
    initial_lengths: Vec<f32>,
}

/// The indices of the `true` flags.
fn indices(flags: &[bool]) -> Vec<u32> {
    (0..flags.len() as u32)
        .filter(|&i| flags[i as usize])
        .collect()
}

/// One flag per point, `true` at `indices`; an index past `n` is an error.
fn flags(indices: &[u32], n: usize) -> Result<Vec<bool>, String> {
    let mut flags = vec![false; n];
    for &i in indices {
        *flags
            .get_mut(i as usize)
            .ok_or_else(|| format!("lattice.fixed: point {i} is out of range for {n} points"))? =
            true;
    }
    Ok(flags)
}

/// A lattice error in words (the deserializer's error is text).
fn why<T>(result: Result<T, LatticeError>) -> Result<T, String> {
    result.map_err(|e| e.to_string())
}

impl LatticeForm {
    fn of(lattice: &Lattice) -> Self {
        let fixed = indices(lattice.fixed());
        let parts = |torus, cut| Self::Mesh {
            positions: lattice.positions().iter().map(|p| p.to_array()).collect(),
            fixed: fixed.clone(),
            springs: lattice.springs().to_vec(),
            triangles: lattice.triangles().to_vec(),
            torus,
            cut,
        };
        let periodic = lattice.periodic_size().zip(lattice.period());
        if let Some(((w, h), period)) = periodic
            && lattice.point_count() != w * h
        {
            let torus = Torus {
                size: [w as u64, h as u64],
                period: period.to_array(),
            };
            return parts(Some(torus), None);
        }
        if let Some(rows) = lattice.grid_rows().filter(|rows| !rows.is_full()) {
            let layout = rows.layout();
            let cut = Cut {
                size: [layout.width as u64, layout.height as u64],
                grid_points: rows.grid_points().collect(),
                initial_lengths: lattice.initial_lengths().to_vec(),
            };
            return parts(None, Some(cut));
        }
        let grid = lattice.periodic_size().or(lattice.grid_size());
        match grid.zip(lattice.grid_spec()) {
            Some(((width, height), (spacing, jitter, jitter_seed))) => Self::Grid {
                width: width as u64,
                height: height as u64,
                spacing,
                jitter,
                jitter_seed,
                periodic: periodic.is_some(),
                fixed,
            },
            None => parts(None, None),
        }
    }

    /// The lattice, validated; `Err` says why there is none.
    fn build(self) -> Result<Lattice, String> {
        match self {
            Self::Grid {
                width,
                height,
                spacing,
                jitter,
                jitter_seed,
                periodic,
                fixed,
            } => {
                // The mask is as large as the grid: check the grid's size first.
                let (w, h) = why(Lattice::check_full_grid(
                    [width, height],
                    periodic,
                    default_max_lattice_bytes(),
                ))?;
                let builder = Lattice::grid(w, h);
                let builder = if periodic {
                    builder.periodic()
                } else {
                    builder
                };
                let builder = builder.spacing(spacing).jitter(jitter, jitter_seed);
                let mask = flags(&fixed, w * h)?;
                why(builder.fixed(FixedPoints::Mask(mask)).build())
            }
            Self::Mesh {
                positions,
                fixed,
                springs,
                triangles,
                torus,
                cut,
            } => {
                let n = positions.len();
                let fixed = flags(&fixed, n)?;
                let positions = positions.into_iter().map(Vec2::from_array).collect();
                let built = why(Lattice::from_parts_with_limit(
                    positions,
                    fixed,
                    springs,
                    triangles,
                    default_max_lattice_bytes(),
                ))?;
                match (torus, cut) {
                    (Some(_), Some(_)) => Err("lattice: both a torus and a cut".into()),
                    (Some(Torus { size, period }), None) => {
                        let (w, h) = why(Lattice::check_full_grid(
                            size,
                            true,
                            default_max_lattice_bytes(),
                        ))?;
                        let period = Vec2::from_array(period);
                        if !(period.is_finite() && period.x > 0.0 && period.y > 0.0) {
                            return Err("lattice.torus.period: not finite and positive".into());
                        }
                        if n >= w * h {
                            return Err("lattice.torus: a periodic mesh must have fewer points \
                                        than its grid's size"
                                .into());
                        }
                        why(built.on_torus(((w, h), period)))
                    }
                    (None, Some(cut)) => {
                        let lengths = cut.initial_lengths;
                        if lengths.len() != built.spring_count() {
                            return Err(format!(
                                "lattice.cut.initial_lengths: {} lengths for {} springs",
                                lengths.len(),
                                built.spring_count()
                            ));
                        }
                        if !lengths.iter().all(|l| l.is_finite() && *l > 0.0) {
                            return Err(
                                "lattice.cut.initial_lengths: not every length is finite and \
                                 positive"
                                    .into(),
                            );
                        }
                        if cut.grid_points.len() != n {
                            return Err(format!(
                                "lattice.cut.grid_points: {} entries for {n} points",
                                cut.grid_points.len()
                            ));
                        }
                        // The rows are made for the whole grid: its size must be a real one.
                        let (width, height) = why(Lattice::check_full_grid(
                            cut.size,
                            false,
                            default_max_lattice_bytes(),
                        ))?;
                        let layout = GridLayout { width, height };
                        let built = built
                            .with_initial_lengths(lengths)
                            .cut_from(layout, &cut.grid_points);
                        if built.grid_rows().is_none() {
                            return Err(
                                "lattice.cut: the points and springs are not the grid's, in its \
                                 order"
                                    .into(),
                            );
                        }
                        Ok(built)
                    }
                    (None, None) => Ok(built),
                }
            }
        }
    }
}

impl Serialize for SurfaceLattice {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        LatticeForm::of(&self.0).serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for SurfaceLattice {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let form = LatticeForm::deserialize(deserializer)?;
        form.build()
            .map(|lattice| Self(Arc::new(lattice)))
            .map_err(D::Error::custom)
    }
}

/// The JSON form of a [`SurfaceHealth`](super::SurfaceHealth): whether the surface is stopped
/// and why, in words.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct HealthForm {
    pub stopped: bool,
    pub reason: Option<String>,
}
