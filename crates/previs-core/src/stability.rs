//! How large may `tau` be? Near its desired distance a bond acts as a spring of stiffness 2 per
//! round along its direction, so a model's bonds form a stiffness matrix `K` (3 n x 3 n). One round
//! of `v += j; c += tau v` is stable for a mode of stiffness `lambda` while `tau lambda < 4`, so the
//! largest stable step is `4 / lambda_max(K)`.
//!
//! `K` is linearised at the initial positions: bond `b` contributes the Jacobian
//! `J_b = (1 - r^2/s^2) I + 2 r^2 d d^T / s^4` (norm `1 + r^2/s^2`). Two estimates:
//! - a Gershgorin bound, `lambda_max <= max_i sum_b 2 |J_b|`, cheap and safe (it never overstates
//!   the stable step, and may understate it up to about 2x);
//! - a power iteration on `K`, which converges to `lambda_max` from below (so it may overstate the
//!   stable step slightly; it stops at a relative change of 1e-9).
//!
//! Damping and collisions are not included: collisions act like bonds of desired distance 2 only
//! while atoms overlap, and a run that goes unstable anyway is stopped by the runaway check.

use crate::error::ModelError;
use crate::forces::{dot, sub, Vec3};
use crate::model::Model;
use rayon::prelude::*;

/// The stability of a model's bond graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Stability {
    /// Largest stable `tau` by the Gershgorin bound (safe, may be conservative); `inf` without bonds.
    pub gershgorin_tau: f64,
    /// Largest stable `tau` by power iteration (`4 / lambda`); `inf` without bonds.
    pub max_tau: f64,
    /// The stiffest mode's stiffness per round.
    pub lambda: f64,
    /// The atom that moves most in the stiffest mode.
    pub atom: usize,
}

fn jacobian(pi: Vec3, pk: Vec3, r2: f64) -> ([[f64; 3]; 3], f64) {
    let d = sub(pk, pi);
    let s2 = dot(d, d);
    let phi = 1.0 - r2 / s2;
    let c = 2.0 * r2 / (s2 * s2);
    let mut j = [[0.0; 3]; 3];
    for a in 0..3 {
        for b in 0..3 {
            j[a][b] = c * d[a] * d[b] + if a == b { phi } else { 0.0 };
        }
    }
    (j, 1.0 + r2 / s2)
}

impl Model {
    /// The Gershgorin bound alone: `(largest stable tau, atom of the largest row)`.
    pub fn gershgorin_tau(&self) -> (f64, usize) {
        let p = &self.initial_pos;
        let mut worst = (0.0f64, 0usize);
        for i in 0..self.n_atoms() {
            let mut row = 0.0;
            for (k, r2) in self.rows.iter(i) {
                let d = sub(p[k], p[i]);
                row += 2.0 * (1.0 + r2 / dot(d, d));
            }
            if row > worst.0 {
                worst = (row, i);
            }
        }
        (
            if worst.0 > 0.0 {
                4.0 / worst.0
            } else {
                f64::INFINITY
            },
            worst.1,
        )
    }

    /// Both estimates (the power iteration costs up to 500 passes over the bonds).
    pub fn stability(&self) -> Stability {
        let (gershgorin_tau, g_atom) = self.gershgorin_tau();
        if !gershgorin_tau.is_finite() {
            return Stability {
                gershgorin_tau,
                max_tau: f64::INFINITY,
                lambda: 0.0,
                atom: 0,
            };
        }
        let n = self.n_atoms();
        let p = &self.initial_pos;
        // A fixed, non-symmetric start vector: deterministic and unlikely to miss the top mode.
        let mut x: Vec<Vec3> = (0..n)
            .map(|i| {
                let t = i as f64;
                [
                    (t * 0.7548).sin() + 0.1,
                    (t * 1.3177).cos(),
                    (t * 0.4142).sin() - 0.2,
                ]
            })
            .collect();
        let mut y = vec![[0.0; 3]; n];
        let mut lambda = 0.0;
        for _ in 0..500 {
            // Each y[i] from x alone, in the same order whichever thread computes it: the same
            // bits on any number of threads (rayon's global pool; a model's check runs once).
            let xs = &x;
            y.par_iter_mut().enumerate().for_each(|(i, yi)| {
                let mut acc = [0.0; 3];
                for (k, r2) in self.rows.iter(i) {
                    let (j, _) = jacobian(p[i], p[k], r2);
                    let dx = sub(xs[i], xs[k]);
                    for a in 0..3 {
                        acc[a] += dot(j[a], dx);
                    }
                }
                *yi = acc;
            });
            let xx: f64 = x.iter().map(|v| dot(*v, *v)).sum();
            let xy: f64 = x.iter().zip(&y).map(|(a, b)| dot(*a, *b)).sum();
            let yy: f64 = y.iter().map(|v| dot(*v, *v)).sum();
            let next = (xy / xx).abs();
            if yy == 0.0 {
                break;
            }
            let norm = yy.sqrt();
            for (xi, yi) in x.iter_mut().zip(&y) {
                *xi = [yi[0] / norm, yi[1] / norm, yi[2] / norm];
            }
            let done = (next - lambda).abs() <= 1e-9 * next;
            lambda = next;
            if done {
                break;
            }
        }
        let atom = (0..n)
            .max_by(|&a, &b| dot(x[a], x[a]).total_cmp(&dot(x[b], x[b])))
            .unwrap_or(g_atom);
        let max_tau = if lambda > 0.0 {
            (4.0 / lambda).max(gershgorin_tau)
        } else {
            f64::INFINITY
        };
        Stability {
            gershgorin_tau,
            max_tau,
            lambda,
            atom,
        }
    }

    /// `Ok` if `tau` is stable for the bonds; the cheap bound first, the power iteration only if
    /// that bound is exceeded.
    pub fn check_stability(&self) -> Result<(), ModelError> {
        if self.tau <= self.gershgorin_tau().0 {
            return Ok(());
        }
        let s = self.stability();
        if self.tau < s.max_tau {
            Ok(())
        } else {
            Err(ModelError::Unstable {
                tau: self.tau,
                max_tau: s.max_tau,
                lambda: s.lambda,
                atom: s.atom,
            })
        }
    }
}
