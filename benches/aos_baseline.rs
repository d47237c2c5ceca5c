//! The benchmark's baseline: a straightforward single-threaded array-of-structs implementation
//! of the original scheme's step, with a struct per point and per spring and forces scattered spring
//! by spring. Same model, same order of operations as `bevy_mudcrack::model::step`, so the same
//! results bit for bit (checked by tests/baseline.rs).

use bevy::math::Vec2;
use bevy_mudcrack::Surface;

/// One point.
#[derive(Clone, Copy, Debug)]
pub struct Point {
    pub position: Vec2,
    pub velocity: Vec2,
    pub force: Vec2,
    pub mass: f32,
    pub fixed: bool,
}

/// One spring.
#[derive(Clone, Copy, Debug)]
pub struct Spring {
    pub a: u32,
    pub b: u32,
    pub rest_length: f32,
    pub initial_length: f32,
    pub stiffness: f32,
    pub breaking_strain: f32,
    pub alive: bool,
}

/// A whole surface as two vectors of structs.
#[derive(Clone, Debug)]
pub struct AosSurface {
    pub points: Vec<Point>,
    pub springs: Vec<Spring>,
    pub alpha: f32,
    pub damping: f32,
    pub shrink_rate: f32,
    pub dt: f32,
}

impl AosSurface {
    /// The same initial state as a crate `Surface` (same lattice, parameters and draws).
    pub fn from_surface(s: &Surface) -> Self {
        let p = s.points();
        let sp = s.springs();
        Self {
            points: (0..p.len())
                .map(|i| Point {
                    position: p.positions[i],
                    velocity: p.velocities[i],
                    force: p.forces[i],
                    mass: p.masses[i],
                    fixed: p.fixed[i],
                })
                .collect(),
            springs: (0..sp.len())
                .map(|i| Spring {
                    a: sp.ends[i][0],
                    b: sp.ends[i][1],
                    rest_length: sp.rest_lengths[i],
                    initial_length: sp.initial_lengths[i],
                    stiffness: sp.stiffness[i],
                    breaking_strain: sp.breaking_strain[i],
                    alive: sp.alive[i],
                })
                .collect(),
            alpha: s.params().alpha,
            damping: s.params().damping,
            shrink_rate: s.params().shrink_rate,
            dt: s.params().dt,
        }
    }

    /// One step: forces (and breaking), shrink, integrate.
    pub fn step(&mut self) {
        for spring in &mut self.springs {
            if !spring.alive {
                continue;
            }
            let (a, b) = (spring.a as usize, spring.b as usize);
            let d = self.points[b].position - self.points[a].position;
            let l = d.length();
            let strain = (l - spring.rest_length) / spring.rest_length;
            if strain >= spring.breaking_strain {
                spring.alive = false;
                continue;
            }
            let direction = if l > 0.0 { d / l } else { Vec2::ZERO };
            let f = direction * (spring.stiffness * (l - spring.rest_length));
            self.points[a].force += f;
            self.points[b].force -= f;
        }
        let rate = self.dt * self.shrink_rate;
        for spring in &mut self.springs {
            let target = self.alpha * spring.initial_length;
            spring.rest_length += rate * (target - spring.rest_length);
        }
        for point in &mut self.points {
            if !point.fixed {
                point.velocity =
                    self.damping * (point.velocity + self.dt * point.force / point.mass);
                point.position += self.dt * point.velocity;
            }
            point.force = Vec2::ZERO;
        }
    }

    /// Number of dead springs.
    pub fn broken(&self) -> usize {
        self.springs.iter().filter(|s| !s.alive).count()
    }
}
