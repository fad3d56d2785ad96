//! The paper's force laws (section 2.3) as small free functions, and the potentials they derive
//! from (docs/model.md, "Energy"). `d = c_k - c_i` throughout; every force is the impulse on atom `i`.

/// A position, velocity or impulse in R^3.
pub type Vec3 = [f64; 3];

#[inline(always)]
pub(crate) fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
pub(crate) fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `|d|^2` of a pair's `d` as every build of the round computes it: `dx dx`, then `dy dy` and
/// `dz dz` added by fused multiply-adds (two roundings fewer than the plain dot product).
#[inline(always)]
pub fn length2(d: Vec3) -> f64 {
    d[2].mul_add(d[2], d[1].mul_add(d[1], d[0] * d[0]))
}

/// `acc + f d`, each axis one fused multiply-add: how every build of the round adds a pair's
/// term `f d` to a sum.
#[inline(always)]
pub fn add_term(acc: Vec3, f: f64, d: Vec3) -> Vec3 {
    [
        f.mul_add(d[0], acc[0]),
        f.mul_add(d[1], acc[1]),
        f.mul_add(d[2], acc[2]),
    ]
}

/// The contact distance: two unit balls touch when their centres are 2 apart.
pub const CONTACT: f64 = 2.0;
/// `CONTACT^2`, the `4` of the collision force.
pub const CONTACT2: f64 = CONTACT * CONTACT;

/// Damping force `f_d(i, m) = -m v_i`.
#[inline(always)]
pub fn damping_impulse(m: f64, v: Vec3) -> Vec3 {
    [-m * v[0], -m * v[1], -m * v[2]]
}

/// The scalar factor of the bond force: `f_b(i, r, k) = d (1 - r^2 / |d|^2)`, given `|d|^2` and `r^2`.
#[inline(always)]
pub fn bond_factor(s2: f64, r2: f64) -> f64 {
    1.0 - r2 / s2
}

/// Bond force `f_b(i, r, k) = d (1 - r^2 |d|^-2)` with `r2 = r^2`.
#[inline(always)]
pub fn bond_impulse(ci: Vec3, ck: Vec3, r2: f64) -> Vec3 {
    let d = sub(ck, ci);
    let f = bond_factor(length2(d), r2);
    [d[0] * f, d[1] * f, d[2] * f]
}

/// The scalar factor of the collision force, `min(0, 1 - 4 |d|^-2)`: zero unless `|d| < 2`.
#[inline(always)]
pub fn collision_factor(s2: f64) -> f64 {
    if s2 < CONTACT2 {
        1.0 - CONTACT2 / s2
    } else {
        0.0
    }
}

/// Collision force `f_c(i, k) = d min(0, 1 - 4 |d|^-2)`: pushes overlapping atoms apart.
#[inline(always)]
pub fn collision_impulse(ci: Vec3, ck: Vec3) -> Vec3 {
    let d = sub(ck, ci);
    let f = collision_factor(length2(d));
    [d[0] * f, d[1] * f, d[2] * f]
}

/// Bond potential `U_b(s) = s^2/2 - r^2 ln s`, whose negative gradient is the bond force.
#[inline]
pub fn bond_potential(s2: f64, r2: f64) -> f64 {
    0.5 * s2 - 0.5 * r2 * s2.ln()
}

/// Collision potential `U_c(s) = s^2/2 - 4 ln s + 4 ln 2 - 2` for `s < 2`, zero beyond.
#[inline]
pub fn collision_potential(s2: f64) -> f64 {
    if s2 < CONTACT2 {
        0.5 * s2 - 2.0 * s2.ln() + 4.0 * std::f64::consts::LN_2 - 2.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn neg(a: Vec3) -> Vec3 {
        [-a[0], -a[1], -a[2]]
    }

    #[test]
    fn pair_forces_are_antisymmetric() {
        let a = [0.3, -1.2, 0.7];
        let b = [1.1, -0.4, 1.9];
        assert_eq!(bond_impulse(a, b, 2.0), neg(bond_impulse(b, a, 2.0)));
        assert_eq!(collision_impulse(a, b), neg(collision_impulse(b, a)));
    }

    #[test]
    fn bond_rests_at_desired_distance_and_pulls_when_stretched() {
        let f = bond_impulse([0.0; 3], [1.5, 0.0, 0.0], 1.5 * 1.5);
        assert!(f[0].abs() < 1e-15);
        assert!(bond_impulse([0.0; 3], [2.0, 0.0, 0.0], 1.0)[0] > 0.0);
        assert!(bond_impulse([0.0; 3], [0.5, 0.0, 0.0], 1.0)[0] < 0.0);
    }

    #[test]
    fn collision_pushes_only_while_overlapping() {
        assert!(collision_impulse([0.0; 3], [1.0, 0.0, 0.0])[0] < 0.0);
        assert_eq!(collision_impulse([0.0; 3], [2.0, 0.0, 0.0]), [0.0; 3]);
        assert_eq!(collision_impulse([0.0; 3], [3.0, 0.0, 0.0]), [0.0; 3]);
    }

    #[test]
    fn forces_are_minus_gradients_of_potentials() {
        // d/ds U at s: compare the radial force with a central difference.
        for &(s, r2) in &[(0.7, 1.0), (1.3, 0.125), (1.9, 4.0)] {
            let h = 1e-6;
            let du_b =
                (bond_potential((s + h) * (s + h), r2) - bond_potential((s - h) * (s - h), r2)) / (2.0 * h);
            let f_b = bond_impulse([0.0; 3], [s, 0.0, 0.0], r2)[0]; // force on i toward k = +dU/ds
            assert!((du_b - f_b).abs() < 1e-7, "bond s={s}: {du_b} vs {f_b}");
            let du_c =
                (collision_potential((s + h) * (s + h)) - collision_potential((s - h) * (s - h))) / (2.0 * h);
            let f_c = collision_impulse([0.0; 3], [s, 0.0, 0.0])[0];
            assert!((du_c - f_c).abs() < 1e-7, "collision s={s}: {du_c} vs {f_c}");
        }
        assert!(collision_potential(4.0).abs() < 1e-15);
    }
}
