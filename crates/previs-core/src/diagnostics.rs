//! Diagnostics of docs/model.md: the energy `H` whose near-conservation shows the engine is honest, and
//! the total momentum. With unit mass and unit step, the round is symplectic Euler for
//! `H = tau/2 sum |v|^2 + sum U_b + sum U_c - sum g . c`.

use crate::forces::{bond_potential, collision_potential, dot, sub, Vec3};
use crate::model::Model;

/// The parts of `H` at one state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Energy {
    /// `tau/2 sum |v|^2` (held atoms included).
    pub kinetic: f64,
    /// `sum over bonds U_b(|d|)`.
    pub bond: f64,
    /// `sum over allowed pairs closer than 2 of U_c(|d|)`.
    pub collision: f64,
    /// `-sum g . c`: the potential of the constant impulses.
    pub gravity: f64,
}

impl Energy {
    /// `H`, the sum of the parts.
    pub fn total(&self) -> f64 {
        self.kinetic + self.bond + self.collision + self.gravity
    }
}

impl Model {
    /// The energy of the state `(pos, vel)`.
    pub fn energy(&self, pos: &[Vec3], vel: &[Vec3]) -> Energy {
        let kinetic = 0.0 + 0.5 * self.tau * vel.iter().map(|v| dot(*v, *v)).sum::<f64>();
        let bond = self
            .bonds
            .iter()
            .zip(&self.desired)
            .map(|(&[i, k], &r)| {
                let d = sub(pos[k as usize], pos[i as usize]);
                bond_potential(dot(d, d), r * r)
            })
            .sum();
        let collision = self
            .contacts(pos)
            .iter()
            .map(|&[i, k]| {
                let d = sub(pos[k as usize], pos[i as usize]);
                collision_potential(dot(d, d))
            })
            .sum();
        let gravity = 0.0
            - pos
                .iter()
                .zip(&self.gravity)
                .map(|(c, g)| dot(*c, *g))
                .sum::<f64>();
        Energy {
            kinetic,
            bond,
            collision,
            gravity,
        }
    }
}

/// Total momentum `sum v` (unit masses).
pub fn momentum(vel: &[Vec3]) -> Vec3 {
    vel.iter()
        .fold([0.0; 3], |a, v| [a[0] + v[0], a[1] + v[1], a[2] + v[2]])
}
