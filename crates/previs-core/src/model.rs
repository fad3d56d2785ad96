//! The immutable model: atoms' initial state, bonds with desired distances, collision rules by
//! component, damping, gravity and held atoms. Built from a [`ModelSpec`] by [`Model::new`], which
//! validates everything and reports the first problem as a [`ModelError`].

use crate::cells::CellGrid;
use crate::error::ModelError;
use crate::forces::{dot, sub, Vec3, CONTACT, CONTACT2};

/// Everything a user states about a model, as plain arrays. Indices are `i64` so that negative or
/// out-of-range values can be reported rather than wrapped.
#[derive(Debug, Clone, Default)]
pub struct ModelSpec {
    /// `(n_atoms, 3)`: initial centres, in atom radii.
    pub positions: Vec<Vec3>,
    /// `(n_atoms, 3)`: initial velocities, radii per unit time; empty = all at rest.
    pub velocities: Vec<Vec3>,
    /// The time step of `c(n+1) = c(n) + tau v(n+1)`.
    pub tau: f64,
    /// `(n_bonds, 2)`: bonded atom pairs, each pair once (either order).
    pub bonds: Vec<[i64; 2]>,
    /// `(n_bonds,)`: desired distance of each bond; `None` = the initial distance.
    pub desired: Option<Vec<f64>>,
    /// `(n_atoms,)`: component index of each atom, `0..n_groups`; empty = all in component 0.
    pub groups: Vec<i64>,
    /// Number of components; `0` = one more than the largest index used.
    pub n_groups: usize,
    /// Pairs of components whose atoms may collide. `(g, g)` = all atoms of `g` with each other.
    pub collide: Vec<[i64; 2]>,
    /// `(component, gap)`: atoms `i`, `k` of one component collide iff `|i - k| >= gap`, with `i`,
    /// `k` their indices within the component (the paper's `|i - k| >= 8`).
    pub self_collide: Vec<(i64, i64)>,
    /// `(n_atoms,)`: damping coefficient `m` in [0, 1]; empty = none.
    pub damping: Vec<f64>,
    /// `(n_atoms, 3)`: constant external impulse per round (gravity); empty = none.
    pub gravity: Vec<Vec3>,
    /// `(n_atoms,)`: held atoms keep their velocity (the paper's inelastic surface); empty = none.
    pub held: Vec<bool>,
    /// `(a, b, mu)`: Coulomb friction coefficient `mu >= 0` between components `a` and `b` (either
    /// order; `(g, g)` within `g`), only on pairs that may collide; unnamed pairs have none
    /// (see [`crate::friction`]).
    pub friction: Vec<(i64, i64, f64)>,
}

/// A validated model. Immutable once built; [`crate::World`] holds the changing state.
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) tau: f64,
    /// `(n_atoms, 3)` each: the state at round 0.
    pub(crate) initial_pos: Vec<Vec3>,
    pub(crate) initial_vel: Vec<Vec3>,
    /// `(n_bonds, 2)` with `i < k`, and `(n_bonds,)`: the bonds as given, for reporting.
    pub(crate) bonds: Vec<[u32; 2]>,
    pub(crate) desired: Vec<f64>,
    /// Bonds per atom, both ends, sorted by partner, in rows of four atoms (see [`BondRows`]).
    pub(crate) rows: BondRows,
    /// `(n_atoms,)`: component of each atom, and its index within the component.
    pub(crate) group: Vec<u32>,
    pub(crate) local: Vec<u32>,
    pub(crate) n_groups: usize,
    /// `(n_groups, n_groups)` row-major: may atoms of these two different components collide.
    pub(crate) allow: Vec<bool>,
    /// `(n_groups,)`: minimum index gap for collisions within a component; 0 = none.
    pub(crate) self_gap: Vec<u32>,
    /// `(n_atoms,)`: does the atom take part in any collision (its component collides with some).
    pub(crate) collides: Vec<bool>,
    /// `(n_atoms,)`, `(n_atoms, 3)`, `(n_atoms,)`.
    pub(crate) damping: Vec<f64>,
    pub(crate) gravity: Vec<Vec3>,
    pub(crate) held: Vec<bool>,
    /// Does any atom have damping, or gravity other than `+0.0` bit for bit (so that a round may
    /// skip reading them)?
    pub(crate) any_damping: bool,
    pub(crate) any_gravity: bool,
    /// The damping and the gravity of every atom that is not held, where they all have the same
    /// (bit for bit): a row of four free atoms then needs no read of them.
    pub(crate) free_damping: Option<f64>,
    pub(crate) free_gravity: Option<Vec3>,
    /// `(n_groups, n_groups)` row-major, symmetric: friction coefficients (all `0.0`: none).
    pub(crate) mu: Vec<f64>,
    /// Does any pair of components have friction (`mu > 0`)?
    pub(crate) any_friction: bool,
    /// Does every pair of components that may collide have friction?
    pub(crate) every_collision_rubs: bool,
}

/// The value `v(i)` of every atom `i` that is not held, if they all have the same bits (`None` if
/// they differ or every atom is held).
fn common_to_free<T: Copy, B: PartialEq>(
    held: &[bool],
    v: impl Fn(usize) -> T,
    bits: impl Fn(T) -> B,
) -> Option<T> {
    let mut free = (0..held.len()).filter(|&i| !held[i]);
    let first = v(free.next()?);
    free.all(|i| bits(v(i)) == bits(first)).then_some(first)
}

fn check_len(what: &'static str, got: usize, expected: usize) -> Result<(), ModelError> {
    if got == expected {
        Ok(())
    } else {
        Err(ModelError::Length { what, expected, got })
    }
}

fn check_finite3(what: &'static str, v: &[Vec3]) -> Result<(), ModelError> {
    for (atom, p) in v.iter().enumerate() {
        for &x in p {
            if !x.is_finite() {
                return Err(ModelError::NonFinite { what, atom, value: x });
            }
        }
    }
    Ok(())
}

fn or_default<T: Clone>(v: &[T], n: usize, d: T) -> Vec<T> {
    if v.is_empty() {
        vec![d; n]
    } else {
        v.to_vec()
    }
}

impl Model {
    /// Validate `spec` and build the model; the first problem found is returned.
    pub fn new(spec: &ModelSpec) -> Result<Model, ModelError> {
        let n = spec.positions.len();
        if !(spec.tau.is_finite() && spec.tau > 0.0) {
            return Err(ModelError::Tau { value: spec.tau });
        }
        check_finite3("position", &spec.positions)?;
        let vel = or_default(&spec.velocities, n, [0.0; 3]);
        check_len("velocities", vel.len(), n)?;
        check_finite3("velocity", &vel)?;
        let damping = or_default(&spec.damping, n, 0.0);
        check_len("damping", damping.len(), n)?;
        for (atom, &m) in damping.iter().enumerate() {
            if !(0.0..=1.0).contains(&m) {
                return Err(ModelError::Damping { atom, value: m });
            }
        }
        let gravity = or_default(&spec.gravity, n, [0.0; 3]);
        check_len("gravity", gravity.len(), n)?;
        check_finite3("gravity", &gravity)?;
        let held = or_default(&spec.held, n, false);
        check_len("held", held.len(), n)?;

        let (bonds, desired) = check_bonds(&spec.bonds, spec.desired.as_deref(), &spec.positions)?;
        let rows = BondRows::new(n, &bonds, &desired);

        // Components and collision rules.
        let groups = or_default(&spec.groups, n, 0);
        check_len("groups", groups.len(), n)?;
        let used = groups.iter().copied().max().map_or(1, |g| g + 1).max(1);
        let n_groups = if spec.n_groups == 0 {
            used as usize
        } else {
            spec.n_groups
        };
        let mut group = Vec::with_capacity(n);
        for (atom, &g) in groups.iter().enumerate() {
            if g < 0 || g as usize >= n_groups {
                return Err(ModelError::GroupOfAtom {
                    atom,
                    group: g,
                    n_groups,
                });
            }
            group.push(g as u32);
        }
        let check_group = |what: &'static str, g: i64| -> Result<usize, ModelError> {
            if g < 0 || g as usize >= n_groups {
                Err(ModelError::Group {
                    what,
                    group: g,
                    n_groups,
                })
            } else {
                Ok(g as usize)
            }
        };
        let mut allow = vec![false; n_groups * n_groups];
        let mut self_gap = vec![0u32; n_groups];
        let mut gap_given = vec![false; n_groups];
        for &[a, b] in &spec.collide {
            let (a, b) = (
                check_group("a collide rule", a)?,
                check_group("a collide rule", b)?,
            );
            if a == b {
                if gap_given[a] {
                    return Err(ModelError::GapTwice { group: a });
                }
                gap_given[a] = true;
                self_gap[a] = 1;
            } else {
                allow[a * n_groups + b] = true;
                allow[b * n_groups + a] = true;
            }
        }
        for &(g, gap) in &spec.self_collide {
            let g = check_group("a self-collision rule", g)?;
            if gap < 1 || gap > u32::MAX as i64 {
                return Err(ModelError::Gap { group: g, gap });
            }
            if gap_given[g] {
                return Err(ModelError::GapTwice { group: g });
            }
            gap_given[g] = true;
            self_gap[g] = gap as u32;
        }
        let mut count = vec![0u32; n_groups];
        let local: Vec<u32> = group
            .iter()
            .map(|&g| {
                let l = count[g as usize];
                count[g as usize] += 1;
                l
            })
            .collect();
        let group_collides: Vec<bool> = (0..n_groups)
            .map(|g| self_gap[g] > 0 || (0..n_groups).any(|h| allow[g * n_groups + h] && count[h] > 0))
            .collect();
        let collides = group.iter().map(|&g| group_collides[g as usize]).collect();
        let mu = check_friction(&spec.friction, n_groups, &allow, &self_gap, check_group)?;
        let every_collision_rubs = (0..n_groups * n_groups).all(|ab| {
            let (a, b) = (ab / n_groups, ab % n_groups);
            let collide = if a == b { self_gap[a] > 0 } else { allow[ab] };
            !collide || mu[ab] > 0.0
        });

        let model = Model {
            tau: spec.tau,
            initial_pos: spec.positions.clone(),
            initial_vel: vel,
            bonds,
            desired,
            rows,
            group,
            local,
            n_groups,
            allow,
            self_gap,
            collides,
            any_damping: damping.iter().any(|&d| d != 0.0),
            any_gravity: gravity.iter().flatten().any(|g| g.to_bits() != 0),
            free_damping: common_to_free(&held, |i| damping[i], f64::to_bits),
            free_gravity: common_to_free(&held, |i| gravity[i], |g| g.map(f64::to_bits)),
            damping,
            gravity,
            held,
            any_friction: mu.iter().any(|&x| x > 0.0),
            every_collision_rubs,
            mu,
        };
        model.check_coincident()?;
        Ok(model)
    }

    /// Two atoms that bond or may collide must not start at the same point.
    fn check_coincident(&self) -> Result<(), ModelError> {
        let p = &self.initial_pos;
        for &[i, k] in &self.bonds {
            let (i, k) = (i as usize, k as usize);
            if p[i] == p[k] {
                return Err(ModelError::Coincident {
                    i,
                    k,
                    why: "bond",
                    at: p[i],
                });
            }
        }
        let grid = self.contact_grid(p);
        for i in 0..self.n_atoms() {
            if !self.collides[i] {
                continue;
            }
            let mut found = None;
            grid.for_each_near(p[i], |k| {
                if found.is_none() && k > i && p[k] == p[i] && self.may_collide(i, k) {
                    found = Some(k);
                }
            });
            if let Some(k) = found {
                return Err(ModelError::Coincident {
                    i,
                    k,
                    why: "may collide",
                    at: p[i],
                });
            }
        }
        Ok(())
    }

    /// The same model with its bonds replaced (grip, release, weld, tear while running).
    /// Desired distances default to the distances at `positions`, which is also where the new
    /// bonds are checked for coincident atoms.
    pub fn with_bonds(
        &self,
        bonds: &[[i64; 2]],
        desired: Option<&[f64]>,
        positions: &[Vec3],
    ) -> Result<Model, ModelError> {
        let (bonds, desired) = check_bonds(bonds, desired, positions)?;
        for &[i, k] in &bonds {
            let (i, k) = (i as usize, k as usize);
            if positions[i] == positions[k] {
                return Err(ModelError::Coincident {
                    i,
                    k,
                    why: "bond",
                    at: positions[i],
                });
            }
        }
        let rows = BondRows::new(self.n_atoms(), &bonds, &desired);
        Ok(Model {
            bonds,
            desired,
            rows,
            ..self.clone()
        })
    }

    /// The same model with its bond rows also stored as [`SlotPatterns`] wherever they can be
    /// (`on`), or never: the results are the same (for tests of both round kernels).
    #[doc(hidden)]
    pub fn with_slot_patterns(&self, on: bool) -> Model {
        let mut m = self.clone();
        let r = &m.rows;
        m.rows.patterns = on
            .then(|| SlotPatterns::new(&r.start, &r.partner, &r.r2, true))
            .flatten();
        m
    }

    /// Are the bond rows also stored as slot patterns (for tests)?
    #[doc(hidden)]
    pub fn has_slot_patterns(&self) -> bool {
        self.rows.patterns.is_some()
    }

    /// May atoms `i` and `k` (`i != k`) collide under the model's rules?
    #[inline(always)]
    pub fn may_collide(&self, i: usize, k: usize) -> bool {
        let (gi, gk) = (self.group[i] as usize, self.group[k] as usize);
        if gi == gk {
            let gap = self.self_gap[gi];
            gap > 0 && self.local[i].abs_diff(self.local[k]) >= gap
        } else {
            self.allow[gi * self.n_groups + gk]
        }
    }

    /// Number of atoms.
    pub fn n_atoms(&self) -> usize {
        self.initial_pos.len()
    }
    /// Number of bonds (each pair counted once).
    pub fn n_bonds(&self) -> usize {
        self.bonds.len()
    }
    /// Number of components.
    pub fn n_groups(&self) -> usize {
        self.n_groups
    }
    /// The time step.
    pub fn tau(&self) -> f64 {
        self.tau
    }
    /// `(n_bonds, 2)`, `i < k`: the bonds.
    pub fn bonds(&self) -> &[[u32; 2]] {
        &self.bonds
    }
    /// `(n_bonds,)`: the desired distance of each bond.
    pub fn desired(&self) -> &[f64] {
        &self.desired
    }
    /// `(n_atoms, 3)`: positions at round 0.
    pub fn initial_positions(&self) -> &[Vec3] {
        &self.initial_pos
    }
    /// `(n_atoms, 3)`: velocities at round 0.
    pub fn initial_velocities(&self) -> &[Vec3] {
        &self.initial_vel
    }
    /// `(n_atoms,)`: component of each atom.
    pub fn groups(&self) -> &[u32] {
        &self.group
    }
    /// `(n_atoms,)`: damping coefficients.
    pub fn damping(&self) -> &[f64] {
        &self.damping
    }
    /// `(n_atoms, 3)`: constant impulse per round.
    pub fn gravity(&self) -> &[Vec3] {
        &self.gravity
    }
    /// `(n_atoms,)`: held atoms.
    pub fn held(&self) -> &[bool] {
        &self.held
    }
    /// The friction coefficient between components `a` and `b` (0: none).
    pub fn friction(&self, a: usize, b: usize) -> f64 {
        self.mu[a * self.n_groups + b]
    }
    /// Does any pair of components have friction?
    pub fn has_friction(&self) -> bool {
        self.any_friction
    }

    /// A grid of the atoms that take part in collisions, for one-off queries within the contact
    /// distance (the rounds use the neighbour list instead).
    fn contact_grid(&self, pos: &[Vec3]) -> CellGrid {
        let members: Vec<u32> = (0..pos.len() as u32)
            .filter(|&i| self.collides[i as usize])
            .collect();
        let mut grid = CellGrid::default();
        grid.build(pos, &members, CONTACT);
        grid
    }

    /// All pairs `(i, k)`, `i < k`, that may collide and are closer than 2 at `pos`.
    pub fn contacts(&self, pos: &[Vec3]) -> Vec<[u32; 2]> {
        let grid = self.contact_grid(pos);
        let mut out = vec![];
        for i in 0..pos.len() {
            if self.collides[i] {
                grid.for_each_near(pos[i], |k| {
                    if k > i && self.may_collide(i, k) {
                        let d = sub(pos[k], pos[i]);
                        if dot(d, d) < CONTACT2 {
                            out.push([i as u32, k as u32]);
                        }
                    }
                });
            }
        }
        out.sort_unstable();
        out
    }
}

/// The symmetric `(n_groups, n_groups)` friction table from `(a, b, mu)` rows: components in
/// range, `mu` finite and `>= 0`, each pair one that may collide (and named once).
fn check_friction(
    rows: &[(i64, i64, f64)],
    n_groups: usize,
    allow: &[bool],
    self_gap: &[u32],
    check_group: impl Fn(&'static str, i64) -> Result<usize, ModelError>,
) -> Result<Vec<f64>, ModelError> {
    let mut mu = vec![0.0; n_groups * n_groups];
    let mut given = vec![false; n_groups * n_groups];
    for (row, &(a, b, x)) in rows.iter().enumerate() {
        let (a, b) = (
            check_group("a friction rule", a)?,
            check_group("a friction rule", b)?,
        );
        if !(x.is_finite() && x >= 0.0) {
            return Err(ModelError::Friction { row, a, b, value: x });
        }
        let collide = if a == b {
            self_gap[a] > 0
        } else {
            allow[a * n_groups + b]
        };
        if !collide {
            return Err(ModelError::FrictionWithoutCollision { row, a, b });
        }
        if given[a * n_groups + b] {
            return Err(ModelError::FrictionTwice { row, a, b });
        }
        for (p, q) in [(a, b), (b, a)] {
            mu[p * n_groups + q] = x;
            given[p * n_groups + q] = true;
        }
    }
    Ok(mu)
}

/// Validate bonds: indices in range, no self-bonds or duplicates, desired distances `>= 0`
/// (default: the distance at `positions`).
fn check_bonds(
    given: &[[i64; 2]],
    desired: Option<&[f64]>,
    positions: &[Vec3],
) -> Result<(Vec<[u32; 2]>, Vec<f64>), ModelError> {
    let n = positions.len();
    check_counts(n, given.len())?;
    // The first row with a problem is reported: rows are checked in order for their atoms, and
    // the well-formed rows before the first bad one for a pair bonded twice.
    let mut bonds = Vec::with_capacity(given.len());
    let mut bad = None;
    'rows: for (row, &[a, b]) in given.iter().enumerate() {
        for atom in [a, b] {
            if atom < 0 || atom as usize >= n {
                bad = Some(ModelError::AtomIndex {
                    what: "bond",
                    row,
                    atom,
                    n_atoms: n,
                });
                break 'rows;
            }
        }
        if a == b {
            bad = Some(ModelError::SelfBond {
                bond: row,
                atom: a as usize,
            });
            break;
        }
        bonds.push([a.min(b) as u32, a.max(b) as u32]);
    }
    if let Some((bond, first)) = first_repeat(&bonds, n) {
        let [i, k] = given[bond];
        return Err(ModelError::DuplicateBond {
            bond,
            first,
            i: i as usize,
            k: k as usize,
        });
    }
    if let Some(e) = bad {
        return Err(e);
    }
    let desired = match desired {
        Some(r) => {
            check_len("desired distances", r.len(), bonds.len())?;
            for (bond, &x) in r.iter().enumerate() {
                if !x.is_finite() {
                    return Err(ModelError::NonFiniteBond {
                        what: "desired distance",
                        bond,
                        value: x,
                    });
                }
                if x < 0.0 {
                    return Err(ModelError::NegativeDesired { bond, value: x });
                }
            }
            r.to_vec()
        }
        None => bonds
            .iter()
            .map(|&[i, k]| {
                let d = sub(positions[k as usize], positions[i as usize]);
                dot(d, d).sqrt()
            })
            .collect(),
    };
    Ok((bonds, desired))
}

/// The most atoms a model holds: atom indices are 32-bit in the lists and bond rows.
pub const MAX_ATOMS: usize = u32::MAX as usize;
/// The most bonds a model holds: the bond rows count their slots (two a bond at most) in 32 bits.
pub const MAX_BONDS: usize = (u32::MAX / 2) as usize;

/// Are there few enough atoms and bonds for the engine's 32-bit indices and counts?
fn check_counts(atoms: usize, bonds: usize) -> Result<(), ModelError> {
    for (what, got, most) in [("atoms", atoms, MAX_ATOMS), ("bonds", bonds, MAX_BONDS)] {
        if got > most {
            return Err(ModelError::TooMany { what, got, most });
        }
    }
    Ok(())
}

/// The first row of `bonds` (pairs `[low, high]` of atoms below `n`) that binds a pair an earlier
/// row already binds, and that earlier row. Linear in the bonds (a counting sort by the lower atom,
/// then each atom's few bonds sorted), without a hash set of every pair (for millions of bonds,
/// hundreds of MB).
fn first_repeat(bonds: &[[u32; 2]], n: usize) -> Option<(usize, usize)> {
    // Rows fit 32 bits (`check_counts`).
    debug_assert!(bonds.len() <= MAX_BONDS);
    let mut start = vec![0u32; n + 1];
    for &[a, _] in bonds {
        start[a as usize + 1] += 1;
    }
    for a in 0..n {
        start[a + 1] += start[a];
    }
    // Each atom's bonds to higher atoms as (higher atom, row), rows ascending as placed.
    let mut at = start.clone();
    let mut by_low = vec![(0u32, 0u32); bonds.len()];
    for (row, &[a, b]) in bonds.iter().enumerate() {
        by_low[at[a as usize] as usize] = (b, row as u32);
        at[a as usize] += 1;
    }
    let mut found: Option<(usize, usize)> = None;
    for a in 0..n {
        let mine = &mut by_low[start[a] as usize..start[a + 1] as usize];
        if mine.len() < 2 {
            continue;
        }
        mine.sort_unstable();
        for w in mine.windows(2) {
            // The same pair: the later row repeats the earlier (of three, the second is the
            // first repeat).
            if w[0].0 == w[1].0 && found.is_none_or(|(r, _)| (w[1].1 as usize) < r) {
                found = Some((w[1].1 as usize, w[0].1 as usize));
            }
        }
    }
    found
}

/// Every atom's bonds from both ends, sorted by partner, stored in **rows of four atoms** so that
/// a vector lane can follow one atom: row `g` holds atoms `4g .. 4g + 4`, and bond `s` of atom
/// `i = 4g + l` is entry `4 (start[g] + s) + l` of `partner` (the other atom) and `r2` (the
/// desired distance squared). A row has as many slots as its atom with the most bonds; the
/// other atoms' unused slots name the atom itself with `r2 = 0`, and `count` says how many
/// bonds each atom has. Within a row of atoms with equal bond counts (the inside of a lattice) no
/// entry is wasted, and the row is as large as a CSR of the same bonds.
#[derive(Debug, Clone, Default)]
pub(crate) struct BondRows {
    /// `(n_rows + 1,)`: the first slot of each row.
    pub(crate) start: Vec<u32>,
    /// `(4 n_rows,)`: bonds of each atom (0 past the last atom).
    pub(crate) count: Vec<u32>,
    /// `(4 n_slots,)` each.
    pub(crate) partner: Vec<u32>,
    pub(crate) r2: Vec<f64>,
    /// The same slots by pattern, where few patterns repeat (a lattice): see [`SlotPatterns`].
    pub(crate) patterns: Option<SlotPatterns>,
}

/// One slot of a row of four atoms `i .. i + 4`: lane `l`'s partner is `i + at[l] / 24` (`at` is
/// the byte offset of its position from atom `i`'s, an address the round adds without an index
/// multiply), its desired distance squared `r2[l]` (as in [`BondRows`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(16))]
pub(crate) struct Pattern {
    pub(crate) at: [i32; 4],
    pub(crate) r2: [f64; 4],
}

/// Bytes between consecutive atoms' positions.
pub(crate) const POS_STRIDE: i64 = std::mem::size_of::<Vec3>() as i64;

/// The bond rows as a code per slot into a table of the slots that occur. Inside a lattice the
/// four atoms of a row are bonded alike, and so are the rows, so a large block has a few hundred
/// patterns: a slot then costs 2 bytes to read, not 48 (four partners and four desired distances).
/// Made only where the patterns are few enough to stay in a core's caches and the codes save most
/// of the rows' bytes ([`SlotPatterns::MAX`], [`SlotPatterns::SLOTS_PER_PATTERN`]); the bonds are
/// the same either way, so are the results.
#[derive(Debug, Clone, Default)]
pub(crate) struct SlotPatterns {
    /// `(n_slots,)`: slot `s` of row `g` is `code[start[g] + s]`.
    pub(crate) code: Vec<u16>,
    pub(crate) table: Vec<Pattern>,
}

impl SlotPatterns {
    /// At most this many patterns (48 bytes each: 192 KiB, a fraction of a core's L2).
    const MAX: usize = 4096;
    /// Only with at least this many slots per pattern: fewer, and the table is not worth it.
    const SLOTS_PER_PATTERN: usize = 16;
    /// Only where the rows take at least this many bytes (48 a slot), beyond a core's caches:
    /// rows that stay in cache are read as fast as the patterns, and the patterns save only the
    /// memory traffic of rows that do not.
    const MIN_ROW_BYTES: usize = 16 << 20;

    /// The patterns of the rows `start`, `partner`, `r2` ([`BondRows`]), or `None` where there
    /// are too many, the rows are small, or a byte offset would not fit an i32; with `force`,
    /// wherever there are fewer than 65,535 (for tests).
    fn new(start: &[u32], partner: &[u32], r2: &[f64], force: bool) -> Option<SlotPatterns> {
        let n_rows = start.len() - 1;
        // Byte offsets between the positions of the row's atoms (up to 89 million of them).
        if 4 * n_rows as i64 * POS_STRIDE > i32::MAX as i64 {
            return None;
        }
        let slots = start[n_rows] as usize;
        let limit = if force {
            u16::MAX as usize
        } else if 48 * slots < Self::MIN_ROW_BYTES {
            return None;
        } else {
            Self::MAX.min(slots / Self::SLOTS_PER_PATTERN)
        };
        // Open addressing on the pattern's bits (a std HashMap with its default hasher takes
        // seconds for the tens of millions of slots of a large block).
        let cap = (4 * limit).next_power_of_two();
        let mut index = vec![u16::MAX; cap];
        let mut table: Vec<Pattern> = Vec::new();
        let mut code = Vec::with_capacity(slots);
        for g in 0..n_rows {
            for e in start[g] as usize..start[g + 1] as usize {
                let i = 4 * g;
                let p = Pattern {
                    at: [0, 1, 2, 3]
                        .map(|l| (partner[4 * e + l] as i64 - i as i64) * POS_STRIDE)
                        .map(|d| d as i32),
                    r2: [0, 1, 2, 3].map(|l| r2[4 * e + l]),
                };
                let mut h = 0xcbf2_9ce4_8422_2325u64;
                for l in 0..4 {
                    h = (h ^ p.at[l] as u32 as u64).wrapping_mul(0x0000_0100_0000_01b3);
                    h = (h ^ p.r2[l].to_bits()).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                }
                let mut b = (h ^ (h >> 31)) as usize & (cap - 1);
                let c = loop {
                    match index[b] {
                        u16::MAX => {
                            if table.len() == limit {
                                return None;
                            }
                            index[b] = table.len() as u16;
                            table.push(p);
                            break index[b];
                        }
                        t if table[t as usize].at == p.at
                            && table[t as usize].r2.map(f64::to_bits) == p.r2.map(f64::to_bits) =>
                        {
                            break t
                        }
                        _ => b = (b + 1) & (cap - 1),
                    }
                };
                code.push(c);
            }
        }
        Some(SlotPatterns { code, table })
    }
}

impl BondRows {
    fn new(n: usize, bonds: &[[u32; 2]], desired: &[f64]) -> BondRows {
        let n_rows = n.div_ceil(4);
        let mut count = vec![0u32; 4 * n_rows];
        for &[i, k] in bonds {
            count[i as usize] += 1;
            count[k as usize] += 1;
        }
        let mut start = vec![0u32; n_rows + 1];
        for g in 0..n_rows {
            let slots = count[4 * g..4 * g + 4].iter().copied().max().unwrap_or(0);
            start[g + 1] = start[g] + slots;
        }
        let slots = start[n_rows] as usize;
        // Unused slots: the lane's own atom (the row's first for lanes past the last atom).
        let mut partner = vec![0u32; 4 * slots];
        for g in 0..n_rows {
            for e in 4 * start[g] as usize..4 * start[g + 1] as usize {
                let own = 4 * g + e % 4;
                partner[e] = if own < n { own as u32 } else { (4 * g) as u32 };
            }
        }
        let mut r2 = vec![0.0f64; 4 * slots];
        let mut fill = vec![0u32; n];
        for (&[i, k], &r) in bonds.iter().zip(desired) {
            for (a, b) in [(i as usize, k), (k as usize, i)] {
                let e = 4 * (start[a / 4] + fill[a]) as usize + a % 4;
                partner[e] = b;
                r2[e] = r * r;
                fill[a] += 1;
            }
        }
        // Sort each atom's bonds by partner (a strided run of its row).
        let mut one: Vec<(u32, f64)> = Vec::new();
        for i in 0..n {
            let (base, c) = (4 * start[i / 4] as usize + i % 4, count[i] as usize);
            one.clear();
            one.extend((0..c).map(|s| (partner[base + 4 * s], r2[base + 4 * s])));
            one.sort_unstable_by_key(|e| e.0);
            for (s, &(k, r)) in one.iter().enumerate() {
                partner[base + 4 * s] = k;
                r2[base + 4 * s] = r;
            }
        }
        let patterns = SlotPatterns::new(&start, &partner, &r2, false);
        BondRows {
            start,
            count,
            partner,
            r2,
            patterns,
        }
    }

    /// Atom `i`'s bonds: `(first entry, number of bonds)`; bond `s` is entry `first + 4 s`.
    #[inline(always)]
    pub(crate) fn of(&self, i: usize) -> (usize, usize) {
        (4 * self.start[i / 4] as usize + i % 4, self.count[i] as usize)
    }

    /// Atom `i`'s bonds as `(partner, r^2)`, sorted by partner.
    pub(crate) fn iter(&self, i: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let (base, c) = self.of(i);
        (0..c).map(move |s| (self.partner[base + 4 * s] as usize, self.r2[base + 4 * s]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_atoms_share_damping_and_gravity_only_bit_for_bit() {
        let spec = |damping: Vec<f64>, gravity: Vec<Vec3>| ModelSpec {
            positions: vec![[0.0; 3], [3.0, 0.0, 0.0], [6.0, 0.0, 0.0]],
            tau: 0.1,
            damping,
            gravity,
            held: vec![false, true, false],
            ..Default::default()
        };
        let g = [0.0, 0.0, -0.01];
        // The held atom's values do not count.
        let m = Model::new(&spec(vec![0.1, 0.5, 0.1], vec![g, [1.0; 3], g])).unwrap();
        assert_eq!((m.free_damping, m.free_gravity), (Some(0.1), Some(g)));
        let m = Model::new(&spec(vec![0.1, 0.1, 0.2], vec![g, g, [0.0, -0.0, -0.01]])).unwrap();
        assert_eq!((m.free_damping, m.free_gravity), (None, None));
        let m = Model::new(&spec(vec![], vec![])).unwrap();
        assert_eq!((m.free_damping, m.free_gravity), (Some(0.0), Some([0.0; 3])));
    }

    #[test]
    fn more_atoms_or_bonds_than_32_bits_hold_are_refused_by_name() {
        assert!(check_counts(MAX_ATOMS, MAX_BONDS).is_ok());
        let e = check_counts(MAX_ATOMS, MAX_BONDS + 1).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "the model has {} bonds; previs holds at most {MAX_BONDS}",
                MAX_BONDS + 1
            )
        );
        let e = check_counts(MAX_ATOMS + 1, 0).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("the model has {} atoms", MAX_ATOMS + 1)),
            "{e}"
        );
    }

    #[test]
    fn the_first_bad_bond_row_is_reported_as_a_plain_scan_finds_it() {
        // The reference: rows in order, a hash set of the pairs seen so far.
        fn plain(given: &[[i64; 2]], n: usize) -> Option<String> {
            let mut seen = std::collections::HashMap::new();
            for (row, &[a, b]) in given.iter().enumerate() {
                if a < 0 || b < 0 || a as usize >= n || b as usize >= n {
                    return Some(format!("index {row}"));
                }
                if a == b {
                    return Some(format!("self {row}"));
                }
                if let Some(first) = seen.insert((a.min(b), a.max(b)), row) {
                    return Some(format!("repeat {row} of {first}"));
                }
            }
            None
        }
        let mut g = crate::testing::lcg(99);
        let mut r = |m: u64| ((g() >> 33) % m) as i64;
        let n = 40;
        let positions: Vec<Vec3> = (0..n).map(|i| [3.0 * i as f64, 0.0, 0.0]).collect();
        let mut kinds = [0; 4];
        for _ in 0..400 {
            let rows = 1 + r(120) as usize;
            let mut given: Vec<[i64; 2]> = (0..rows).map(|_| [r(n as u64), r(n as u64)]).collect();
            // Mostly well-formed rows; now and then an atom out of range.
            for g in given.iter_mut() {
                if g[0] == g[1] && r(3) > 0 {
                    g[1] = (g[1] + 1) % n as i64;
                }
                if r(200) == 0 {
                    g[r(2) as usize] = if r(2) == 0 { -1 } else { n as i64 };
                }
            }
            let spec = ModelSpec {
                positions: positions.clone(),
                tau: 0.1,
                bonds: given.clone(),
                ..Default::default()
            };
            let got = match Model::new(&spec) {
                Ok(_) => None,
                Err(ModelError::AtomIndex { row, .. }) => Some(format!("index {row}")),
                Err(ModelError::SelfBond { bond, .. }) => Some(format!("self {bond}")),
                Err(ModelError::DuplicateBond { bond, first, i, k }) => {
                    assert_eq!([i as i64, k as i64], given[bond]);
                    Some(format!("repeat {bond} of {first}"))
                }
                Err(e) => panic!("unexpected {e}"),
            };
            let want = plain(&given, n);
            kinds[match want.as_deref().map(|w| w.split(' ').next().unwrap()) {
                None => 0,
                Some("index") => 1,
                Some("self") => 2,
                _ => 3,
            }] += 1;
            assert_eq!(got, want, "{given:?}");
        }
        assert!(
            kinds.iter().all(|&k| k > 10),
            "every case is exercised: {kinds:?}"
        );
    }

    /// A `n^3` lattice of spacing 1, every pair closer than 1.8 bonded (faces and diagonals).
    fn lattice(n: usize) -> Model {
        let mut positions = vec![];
        for c in 0..n {
            for b in 0..n {
                for a in 0..n {
                    positions.push([a as f64, b as f64, c as f64]);
                }
            }
        }
        let mut bonds = vec![];
        for i in 0..positions.len() {
            for k in i + 1..positions.len() {
                let d = sub(positions[k], positions[i]);
                if dot(d, d) < 1.8 * 1.8 {
                    bonds.push([i as i64, k as i64]);
                }
            }
        }
        Model::new(&ModelSpec {
            positions,
            tau: 0.02,
            bonds,
            ..Default::default()
        })
        .unwrap()
    }

    #[test]
    fn slot_patterns_decode_to_the_bond_rows() {
        let m = lattice(7);
        assert!(!m.has_slot_patterns(), "small rows stay as they are");
        let m = m.with_slot_patterns(true);
        let (r, sp) = (&m.rows, m.rows.patterns.as_ref().unwrap());
        let n_rows = r.start.len() - 1;
        assert_eq!(sp.code.len(), r.start[n_rows] as usize);
        // A lattice's rows repeat: far fewer patterns than slots.
        assert!(sp.table.len() * 3 < sp.code.len(), "{} patterns", sp.table.len());
        for g in 0..n_rows {
            for e in r.start[g] as usize..r.start[g + 1] as usize {
                let p = sp.table[sp.code[e] as usize];
                for l in 0..4 {
                    let at = (4 * g) as i64 * POS_STRIDE + p.at[l] as i64;
                    assert_eq!(at, r.partner[4 * e + l] as i64 * POS_STRIDE);
                    assert_eq!(p.r2[l].to_bits(), r.r2[4 * e + l].to_bits());
                }
            }
        }
    }

    #[test]
    fn bond_rows_hold_every_bond_from_both_ends_sorted_by_partner() {
        let m = lattice(5);
        let mut want: Vec<Vec<(usize, f64)>> = vec![vec![]; m.n_atoms()];
        for (&[i, k], &r) in m.bonds.iter().zip(&m.desired) {
            want[i as usize].push((k as usize, r * r));
            want[k as usize].push((i as usize, r * r));
        }
        for (i, w) in want.iter_mut().enumerate() {
            w.sort_by_key(|e| e.0);
            assert_eq!(m.rows.iter(i).collect::<Vec<_>>(), *w, "atom {i}");
            assert_eq!(m.rows.count[i] as usize, w.len());
        }
        // 125 atoms: the last row holds one atom; its unused lanes have no bonds.
        assert_eq!(m.rows.count[125..], [0, 0, 0]);
    }
}
