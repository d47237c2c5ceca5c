//! Where a crack crosses each broken spring.
//!
//! The crack through a triangle enters by one broken spring and leaves by another. Crossing
//! every spring at its middle would draw a plate edge as a zigzag of half-spacing steps along
//! the lattice's three directions. Instead each crossing is moved along its spring towards the
//! middle of its two neighbours along the crack, a few times over (Laplace smoothing held to the
//! springs), in the initial positions: a straight crack gets a straight edge, a curved one a
//! smooth curve. The crossings depend only on which springs are broken and on the lattice, so
//! the live layers and the bake draw the same edges, and they change only when springs break.

use bevy::math::Vec2;

use crate::model::Lattice;

/// No triangle (a spring on the lattice's border has one).
const NONE: u32 = u32::MAX;
/// Smoothing passes: each one halves a zigzag of the lattice's period several times over.
const PASSES: usize = 8;
/// How near its ends a crossing may move, as a fraction of the spring: a plate keeps a sliver
/// of every broken spring at its points.
const END_MARGIN: f32 = 0.1;
/// The largest roughness, as a fraction of a spring: more would push crossings against the
/// end margin everywhere.
pub const MAX_ROUGHNESS: f32 = 0.4;
/// The roughness noise's feature size, in lattice spacings: wiggles a little over a spacing
/// long, the finest the edge points (about half a spacing apart) can follow.
const ROUGHNESS_SCALE: f32 = 1.5;

/// Where each broken spring is crossed by its crack, as a fraction of the way from its
/// lower-numbered point to the other (what the mud layer reads, one byte a spring).
#[derive(Debug, Clone)]
pub struct CrackCrossings {
    /// The (up to) two triangles of each spring.
    spring_triangles: Vec<[u32; 2]>,
    /// Per spring, the crossing in 1/255ths from the lower-numbered point (128 while it lives).
    bytes: Vec<u8>,
    /// Broken springs when [`Self::update`] last placed the crossings.
    broken_seen: Option<usize>,
    /// How far crossings are moved along their springs by a seeded noise, as a fraction of the
    /// spring (0: not at all).
    roughness: f32,
    /// Scratch: the broken springs, each one's vector from its lower-numbered point to the other,
    /// their neighbours along the crack, two rounds of fractions.
    broken: Vec<u32>,
    along: Vec<Vec2>,
    neighbours: Vec<[Neighbour; 2]>,
    fractions: [Vec<f32>; 2],
}

/// What pulls a crossing, relative to its spring's lower-numbered point: the crossing of another
/// broken spring (its index in the broken list, and the vector to that spring's lower-numbered
/// point), a fixed place (the middle of a triangle whose three springs broke, where cracks
/// meet), or nothing (a crack's tip, or the lattice's border). Made once per placement, so the
/// smoothing passes read only these compact arrays.
#[derive(Debug, Clone, Copy)]
enum Neighbour {
    Crossing(u32, Vec2),
    Fixed(Vec2),
    Nothing,
}

impl CrackCrossings {
    /// Crossings for `lattice` (every spring alive: all at the middle).
    pub fn new(lattice: &Lattice) -> Self {
        let mut spring_triangles = vec![[NONE; 2]; lattice.spring_count()];
        lattice.fill_spring_triangles(&mut spring_triangles);
        Self {
            spring_triangles,
            bytes: vec![128; lattice.spring_count()],
            broken_seen: None,
            roughness: 0.0,
            broken: Vec::new(),
            along: Vec::new(),
            neighbours: Vec::new(),
            fractions: [Vec::new(), Vec::new()],
        }
    }

    /// Moves every crossing along its spring by up to `roughness` of the spring's length
    /// (clamped to `0..=`[`MAX_ROUGHNESS`]; NaN counts as 0), by a smooth noise over the
    /// lattice's initial plane, a little over a spacing across: plate edges wiggle below the
    /// lattice's scale instead of running as smooth polylines. The noise is fixed (no seed), so
    /// the live layers and the bake cut the same edges for the same value. The next
    /// [`Self::update`] places the crossings again.
    pub fn set_roughness(&mut self, roughness: f32) {
        let roughness = if roughness.is_nan() {
            0.0
        } else {
            roughness.clamp(0.0, MAX_ROUGHNESS)
        };
        if roughness != self.roughness {
            self.roughness = roughness;
            self.broken_seen = None;
        }
    }

    /// The roughness the crossings are placed with ([`Self::set_roughness`]).
    pub fn roughness(&self) -> f32 {
        self.roughness
    }

    /// One byte per spring: the crossing in 1/255ths of the way from the spring's
    /// lower-numbered point.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// Spring `s`'s crossing as a fraction of the way from its point `from` (one of its ends).
    pub fn fraction_from(&self, lattice: &Lattice, s: usize, from: u32) -> f32 {
        let t = f32::from(self.bytes[s]) / 255.0;
        let [a, b] = lattice.springs()[s];
        if from == a.min(b) { t } else { 1.0 - t }
    }

    /// Places the crossings for the springs `alive` says are broken, if their number changed
    /// since the last call (springs only ever break). Returns whether the crossings changed.
    /// `alive` must have one flag per spring of the lattice this was made for.
    pub fn update(&mut self, lattice: &Lattice, alive: &[bool]) -> bool {
        let broken = alive.iter().filter(|&&a| !a).count();
        self.update_with_count(lattice, alive, broken)
    }

    /// [`Self::update`] with the count of broken springs known (a surface keeps it), so that a
    /// frame in which none broke costs nothing.
    pub fn update_with_count(&mut self, lattice: &Lattice, alive: &[bool], broken: usize) -> bool {
        if alive.len() != self.bytes.len() || lattice.spring_count() != alive.len() {
            return false;
        }
        if self.broken_seen == Some(broken) {
            return false;
        }
        self.broken_seen = Some(broken);
        self.place(lattice, alive);
        true
    }

    fn place(&mut self, lattice: &Lattice, alive: &[bool]) {
        let springs = lattice.springs();
        let x0 = lattice.positions();
        let tri_springs = lattice.triangle_springs();
        self.broken.clear();
        self.broken
            .extend((0..alive.len() as u32).filter(|&s| !alive[s as usize]));
        // Index of each broken spring in `broken`, through the bytes (reset below).
        let index_of = |s: u32, broken: &[u32]| broken.binary_search(&s).ok().map(|i| i as u32);
        self.neighbours.clear();
        self.along.clear();
        for &s in &self.broken {
            let [a, b] = springs[s as usize];
            let lo = x0[a.min(b) as usize];
            self.along
                .push(lattice.separation(lo, x0[a.max(b) as usize]));
            let pull = self.spring_triangles[s as usize].map(|t| {
                if t == NONE {
                    return Neighbour::Nothing;
                }
                let others = tri_springs[t as usize];
                let dead = others.iter().filter(|&&u| !alive[u as usize]).count();
                match dead {
                    2 => {
                        // The triangle's other broken spring.
                        let u = (others.iter().copied())
                            .find(|&u| u != s && !alive[u as usize])
                            .unwrap_or(s);
                        let [c, d] = springs[u as usize];
                        let to_u = lattice.separation(lo, x0[c.min(d) as usize]);
                        index_of(u, &self.broken)
                            .map_or(Neighbour::Nothing, |j| Neighbour::Crossing(j, to_u))
                    }
                    3 => {
                        let corners = lattice.triangles()[t as usize];
                        let centre = corners
                            .iter()
                            .map(|&c| lattice.separation(lo, x0[c as usize]))
                            .sum::<Vec2>()
                            / 3.0;
                        Neighbour::Fixed(lattice.separation(lo, lo + centre))
                    }
                    _ => Neighbour::Nothing,
                }
            });
            self.neighbours.push(pull);
        }
        let n = self.broken.len();
        for f in &mut self.fractions {
            f.clear();
            f.resize(n, 0.5);
        }
        for pass in 0..PASSES {
            let [from, to] = &mut self.fractions;
            let (from, to) = if pass % 2 == 0 {
                (&*from, to)
            } else {
                (&*to, from)
            };
            for i in 0..n {
                let along = self.along[i];
                // Each neighbour's place, relative to this spring's lower-numbered point.
                let place = |pull: Neighbour| match pull {
                    Neighbour::Crossing(j, to_u) => {
                        Some(to_u + from[j as usize] * self.along[j as usize])
                    }
                    Neighbour::Fixed(p) => Some(p),
                    Neighbour::Nothing => None,
                };
                let [first, second] = self.neighbours[i].map(place);
                to[i] = match (first, second) {
                    (Some(p), Some(q)) => {
                        let target = 0.5 * (p + q);
                        let t = target.dot(along) / along.length_squared().max(f32::MIN_POSITIVE);
                        t.clamp(END_MARGIN, 1.0 - END_MARGIN)
                    }
                    // A tip or the border: it stays where it is.
                    _ => from[i],
                };
            }
        }
        let last = &self.fractions[PASSES % 2];
        let unit = lattice.initial_lengths().first().copied().unwrap_or(1.0);
        let unit = if unit.is_finite() && unit > 0.0 {
            unit
        } else {
            1.0
        };
        self.bytes.fill(128);
        for (i, &s) in self.broken.iter().enumerate() {
            let mut t = last[i];
            if self.roughness > 0.0 {
                let [a, b] = springs[s as usize];
                let lo = x0[a.min(b) as usize];
                let at = lo + t * lattice.separation(lo, x0[a.max(b) as usize]);
                let wiggle = value_noise(at / (unit * ROUGHNESS_SCALE));
                t = (t + self.roughness * wiggle).clamp(END_MARGIN, 1.0 - END_MARGIN);
            }
            self.bytes[s as usize] = (t * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// A smooth noise in −1..=1 over the plane (value noise on the integer grid, smoothstep
/// between its corners), the same on every machine: integer hashing and a few `f32` products.
fn value_noise(p: Vec2) -> f32 {
    let cell = p.floor();
    let f = p - cell;
    let u = f * f * (Vec2::splat(3.0) - 2.0 * f);
    // `as` saturates far out; the noise only needs to be the same for the same point.
    let (x, y) = (cell.x as i64, cell.y as i64);
    let corner = |dx: i64, dy: i64| hash(x.wrapping_add(dx), y.wrapping_add(dy));
    let bottom = corner(0, 0) + (corner(1, 0) - corner(0, 0)) * u.x;
    let top = corner(0, 1) + (corner(1, 1) - corner(0, 1)) * u.x;
    bottom + (top - bottom) * u.y
}

/// A value in −1..=1 for a grid corner (SplitMix64's finaliser).
fn hash(x: i64, y: i64) -> f32 {
    let mut z = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Kills every spring the line through `p` along `dir` crosses, so a crack follows it.
    pub(crate) fn crack_along(lattice: &Lattice, p: Vec2, dir: Vec2) -> Vec<bool> {
        let x0 = lattice.positions();
        let n = Vec2::new(-dir.y, dir.x).normalize();
        lattice
            .springs()
            .iter()
            .map(|&[a, b]| {
                let (pa, pb) = (x0[a as usize], x0[b as usize]);
                // Broken when its ends lie on both sides of the line.
                (pa - p).dot(n) * (pb - p).dot(n) >= 0.0
            })
            .collect()
    }

    #[test]
    fn a_straight_crack_across_the_lattice_is_crossed_on_a_straight_line() {
        let lattice = Lattice::grid(30, 30).build().unwrap();
        // A crack at 90° to the rows, halfway between the lattice's 60° and 120° directions:
        // crossed at the middles, its edge would zigzag by a quarter spacing.
        let p = Vec2::new(12.3, 0.0);
        let alive = crack_along(&lattice, p, Vec2::Y);
        let mut crossings = CrackCrossings::new(&lattice);
        assert!(crossings.update(&lattice, &alive));
        assert!(!crossings.update(&lattice, &alive), "no change, no work");
        let x0 = lattice.positions();
        let mut worst_mid = 0.0f32;
        let mut worst = 0.0f32;
        for (s, &[a, b]) in lattice.springs().iter().enumerate() {
            let (pa, pb) = (x0[a as usize], x0[b as usize]);
            // Away from the top and bottom borders, where the crack has no neighbour.
            if alive[s] || pa.y.min(pb.y) < 4.0 || pa.y.max(pb.y) > 21.0 {
                continue;
            }
            let t = crossings.fraction_from(&lattice, s, a);
            worst = worst.max((pa.lerp(pb, t).x - p.x).abs());
            worst_mid = worst_mid.max((pa.lerp(pb, 0.5).x - p.x).abs());
        }
        assert!(worst_mid > 0.2, "the middles zigzag: {worst_mid}");
        assert!(worst < 0.06, "off the line by {worst} spacings");
    }

    #[test]
    fn roughness_moves_crossings_off_the_smooth_line_by_at_most_its_share() {
        let lattice = Lattice::grid(30, 30).build().unwrap();
        let alive = crack_along(&lattice, Vec2::new(12.3, 0.0), Vec2::Y);
        let mut smooth = CrackCrossings::new(&lattice);
        smooth.update(&lattice, &alive);
        let mut rough = CrackCrossings::new(&lattice);
        rough.set_roughness(0.2);
        assert!(rough.update(&lattice, &alive));
        let moved: Vec<f32> = (0..alive.len())
            .filter(|&s| !alive[s])
            .map(|s| (f32::from(rough.bytes()[s]) - f32::from(smooth.bytes()[s])) / 255.0)
            .collect();
        assert!(
            moved.iter().all(|d| d.abs() <= 0.2 + 1.0 / 255.0),
            "{moved:?}"
        );
        assert!(moved.iter().filter(|d| d.abs() > 0.02).count() > moved.len() / 2);
        // A new roughness places them again; the same one does not.
        rough.set_roughness(0.2);
        assert!(!rough.update(&lattice, &alive));
        rough.set_roughness(0.0);
        assert!(rough.update(&lattice, &alive));
        assert_eq!(rough.bytes(), smooth.bytes());
        rough.set_roughness(f32::NAN);
        assert_eq!(rough.roughness(), 0.0);
        for p in [Vec2::ZERO, Vec2::new(0.3, 7.9), Vec2::splat(-1e9)] {
            assert!((-1.0..=1.0).contains(&value_noise(p)));
        }
    }

    #[test]
    fn crossings_are_the_same_whatever_was_broken_first() {
        let lattice = Lattice::grid(20, 20).build().unwrap();
        let alive = crack_along(&lattice, Vec2::new(7.7, 1.0), Vec2::new(1.0, 0.6));
        let mut once = CrackCrossings::new(&lattice);
        once.update(&lattice, &alive);
        // The same springs broken over two updates.
        let mut half = alive.clone();
        let first_broken = half.iter().position(|a| !a).unwrap();
        half.iter_mut()
            .skip(first_broken + 5)
            .for_each(|a| *a = true);
        let mut twice = CrackCrossings::new(&lattice);
        assert!(twice.update(&lattice, &half));
        assert!(twice.update(&lattice, &alive));
        assert_eq!(once.bytes(), twice.bytes());
        assert!(once.bytes().iter().any(|&b| b != 128));
    }
}
