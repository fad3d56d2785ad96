//! The two error types of the core: [`ModelError`] (bad input, found while building a model) and
//! [`RunError`] (a run that cannot go on). Each variant carries the atom, bond or round it is about,
//! so that the bindings can turn it into one sentence for a user.

use thiserror::Error;

/// Bad input found while building a [`crate::Model`]. Every variant names what is wrong and where.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// An array does not have one entry per atom (or per bond).
    #[error("{what} has {got} entries, expected {expected}")]
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },

    /// A NaN or infinite value in an input array.
    #[error("{what} of atom {atom} is not finite ({value})")]
    NonFinite {
        what: &'static str,
        atom: usize,
        value: f64,
    },

    /// A NaN or infinite per-bond value.
    #[error("{what} of bond {bond} is not finite ({value})")]
    NonFiniteBond {
        what: &'static str,
        bond: usize,
        value: f64,
    },

    /// An atom index outside `0..n_atoms`.
    #[error("{what} {row} names atom {atom}, but the model has {n_atoms} atoms (0..{n_atoms})")]
    AtomIndex {
        what: &'static str,
        row: usize,
        atom: i64,
        n_atoms: usize,
    },

    /// More atoms or bonds than the engine's 32-bit indices and slot counts hold.
    #[error("the model has {got} {what}; previs holds at most {most}")]
    TooMany {
        what: &'static str,
        got: usize,
        most: usize,
    },

    /// A bond from an atom to itself.
    #[error("bond {bond} binds atom {atom} to itself")]
    SelfBond { bond: usize, atom: usize },

    /// The same pair of atoms bonded twice (in either order).
    #[error("bond {bond} binds atoms {i} and {k}, which bond {first} already binds")]
    DuplicateBond {
        bond: usize,
        first: usize,
        i: usize,
        k: usize,
    },

    /// A desired distance below zero.
    #[error("desired distance of bond {bond} is {value}; it must be >= 0")]
    NegativeDesired { bond: usize, value: f64 },

    /// A damping coefficient outside [0, 1].
    #[error("damping of atom {atom} is {value}; it must be in [0, 1]")]
    Damping { atom: usize, value: f64 },

    /// A time step that is not a positive finite number.
    #[error("tau is {value}; it must be a finite number > 0")]
    Tau { value: f64 },

    /// A component index outside `0..n_groups`.
    #[error("{what} names component {group}, but the model has {n_groups} components (0..{n_groups})")]
    Group {
        what: &'static str,
        group: i64,
        n_groups: usize,
    },

    /// An atom's component index outside `0..n_groups`.
    #[error("atom {atom} is in component {group}, but the model has {n_groups} components (0..{n_groups})")]
    GroupOfAtom {
        atom: usize,
        group: i64,
        n_groups: usize,
    },

    /// A minimum index gap of zero (an atom would collide with itself).
    #[error("self-collision gap of component {group} is {gap}; it must be >= 1")]
    Gap { group: usize, gap: i64 },

    /// The self-collision rule of one component given twice.
    #[error("self-collision of component {group} is given twice")]
    GapTwice { group: usize },

    /// Two atoms that bond, or may collide, start at the same point: both forces divide by zero.
    #[error("atoms {i} and {k} {why} but start at the same point {at:?}")]
    Coincident {
        i: usize,
        k: usize,
        why: &'static str,
        at: [f64; 3],
    },

    /// A friction coefficient that is negative, NaN or infinite.
    #[error(
        "friction rule {row} (components {a} and {b}) has mu = {value}; it must be a finite number >= 0"
    )]
    Friction {
        row: usize,
        a: usize,
        b: usize,
        value: f64,
    },

    /// Friction between components whose atoms may not collide (it acts only through contacts).
    #[error("friction rule {row} names components {a} and {b}, whose atoms may not collide; add a collide rule for them")]
    FrictionWithoutCollision { row: usize, a: usize, b: usize },

    /// The friction of one pair of components given twice.
    #[error("friction rule {row} gives components {a} and {b} a coefficient a second time")]
    FrictionTwice { row: usize, a: usize, b: usize },

    /// `tau` is too large for the stiffness of the bond graph.
    #[error(
        "tau = {tau} is too large for the bonds: the largest stable tau is about {max_tau:.6} \
         (stiffest mode {lambda:.4} per round, around atom {atom})"
    )]
    Unstable {
        tau: f64,
        max_tau: f64,
        lambda: f64,
        atom: usize,
    },
}

/// Why a run stopped before it did all the rounds asked for. The state stays at the last good
/// round (`round` - 1 for [`RunError::Runaway`]).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RunError {
    /// Round `round` produced a non-finite or exploding state for `atoms` (the first few).
    #[error(
        "round {round} ran away: {reason} for atom(s) {atoms:?}{more}; the state of round {last_good} is kept",
        more = if *n_bad > atoms.len() { format!(" and {} more", n_bad - atoms.len()) } else { String::new() },
        last_good = round - 1
    )]
    Runaway {
        round: u64,
        atoms: Vec<usize>,
        n_bad: usize,
        reason: &'static str,
    },
}
