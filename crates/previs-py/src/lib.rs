//! previs._core: the Python face of previs-core. Only conversion (numpy <-> Rust) and the one
//! mapping of core errors onto `previs.errors`; the user-facing API, with its documentation and
//! input checking, is the Python package `previs`.

use std::sync::Arc;
use std::time::{Duration, Instant};

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use previs_core::{Model, ModelError, ModelSpec, RunError, Vec3, World};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3::IntoPyObjectExt;

/// Raise `previs.errors.<name>(message)` with extra attributes.
fn raise(py: Python<'_>, name: &str, message: String, attrs: &[Attr]) -> PyErr {
    let made = (|| -> PyResult<PyErr> {
        let cls = py.import("previs.errors")?.getattr(name)?;
        let exc = cls.call1((message.clone(),))?;
        for (k, v) in attrs {
            exc.setattr(*k, v)?;
        }
        Ok(PyErr::from_value(exc))
    })();
    made.unwrap_or_else(|e| e)
}

/// One attribute of an exception: a name and any value Python can hold.
type Attr = (&'static str, Py<PyAny>);

fn attr<'py, T: IntoPyObject<'py>>(py: Python<'py>, name: &'static str, v: T) -> Attr {
    (name, v.into_py_any(py).unwrap_or_else(|_| py.None()))
}

/// `previs.errors.ModelError` (or `StabilityError`) with the variant's fields as attributes:
/// `kind` (the variant, snake case) and, where the variant has them, `atom`, `atoms`, `bond` and
/// `component`, plus its own values (documented in `previs/errors.py`).
fn model_err(py: Python<'_>, e: ModelError) -> PyErr {
    use ModelError as E;
    let mut a: Vec<Attr> = vec![];
    let kind = match &e {
        E::Length { what, expected, got } => {
            a.extend([
                attr(py, "what", *what),
                attr(py, "expected", *expected),
                attr(py, "got", *got),
            ]);
            "length"
        }
        E::NonFinite { what, atom, value } => {
            a.extend([
                attr(py, "what", *what),
                attr(py, "atom", *atom),
                attr(py, "atoms", vec![*atom]),
            ]);
            a.push(attr(py, "value", *value));
            "non_finite"
        }
        E::NonFiniteBond { what, bond, value } => {
            a.extend([
                attr(py, "what", *what),
                attr(py, "bond", *bond),
                attr(py, "value", *value),
            ]);
            "non_finite_bond"
        }
        E::AtomIndex {
            what,
            row,
            atom,
            n_atoms,
        } => {
            a.extend([
                attr(py, "what", *what),
                attr(py, "row", *row),
                attr(py, "atom", *atom),
            ]);
            a.extend([attr(py, "atoms", vec![*atom]), attr(py, "n_atoms", *n_atoms)]);
            if *what == "bond" {
                a.push(attr(py, "bond", *row));
            }
            "atom_index"
        }
        E::TooMany { what, got, most } => {
            a.extend([
                attr(py, "what", *what),
                attr(py, "got", *got),
                attr(py, "most", *most),
            ]);
            "too_many"
        }
        E::SelfBond { bond, atom } => {
            a.extend([
                attr(py, "bond", *bond),
                attr(py, "atom", *atom),
                attr(py, "atoms", vec![*atom]),
            ]);
            "self_bond"
        }
        E::DuplicateBond { bond, first, i, k } => {
            a.extend([
                attr(py, "bond", *bond),
                attr(py, "first", *first),
                attr(py, "atoms", vec![*i, *k]),
            ]);
            "duplicate_bond"
        }
        E::NegativeDesired { bond, value } => {
            a.extend([attr(py, "bond", *bond), attr(py, "value", *value)]);
            "negative_desired"
        }
        E::Damping { atom, value } => {
            a.extend([
                attr(py, "atom", *atom),
                attr(py, "atoms", vec![*atom]),
                attr(py, "value", *value),
            ]);
            "damping"
        }
        E::Tau { value } => {
            a.push(attr(py, "value", *value));
            "tau"
        }
        E::Friction {
            row,
            a: ga,
            b: gb,
            value,
        } => {
            a.extend([
                attr(py, "row", *row),
                attr(py, "component", *ga),
                attr(py, "other_component", *gb),
                attr(py, "value", *value),
            ]);
            "friction"
        }
        E::FrictionWithoutCollision { row, a: ga, b: gb } | E::FrictionTwice { row, a: ga, b: gb } => {
            a.extend([
                attr(py, "row", *row),
                attr(py, "component", *ga),
                attr(py, "other_component", *gb),
            ]);
            if matches!(e, E::FrictionTwice { .. }) {
                "friction_twice"
            } else {
                "friction_without_collision"
            }
        }
        E::Group {
            what,
            group,
            n_groups,
        } => {
            a.extend([attr(py, "what", *what), attr(py, "component", *group)]);
            a.push(attr(py, "n_components", *n_groups));
            "component_index"
        }
        E::GroupOfAtom {
            atom,
            group,
            n_groups,
        } => {
            a.extend([
                attr(py, "atom", *atom),
                attr(py, "atoms", vec![*atom]),
                attr(py, "component", *group),
            ]);
            a.push(attr(py, "n_components", *n_groups));
            "component_of_atom"
        }
        E::Gap { group, gap } => {
            a.extend([attr(py, "component", *group), attr(py, "gap", *gap)]);
            "gap"
        }
        E::GapTwice { group } => {
            a.push(attr(py, "component", *group));
            "gap_twice"
        }
        E::Coincident { i, k, why, at } => {
            a.extend([
                attr(py, "atoms", vec![*i, *k]),
                attr(py, "why", *why),
                attr(py, "at", at.to_vec()),
            ]);
            "coincident"
        }
        E::Unstable {
            tau,
            max_tau,
            lambda,
            atom,
        } => {
            a.extend([
                attr(py, "tau", *tau),
                attr(py, "max_tau", *max_tau),
                attr(py, "stiffest", *lambda),
            ]);
            a.extend([attr(py, "atom", *atom), attr(py, "atoms", vec![*atom])]);
            "unstable"
        }
    };
    a.push(attr(py, "kind", kind));
    let name = if kind == "unstable" {
        "StabilityError"
    } else {
        "ModelError"
    };
    raise(py, name, e.to_string(), &a)
}

/// `previs.errors.RunawayError` with `kind` ("runaway"), `round`, `atoms` (the first few),
/// `n_bad` (how many atoms in all) and `reason`.
fn run_err(py: Python<'_>, e: RunError) -> PyErr {
    let RunError::Runaway {
        round,
        atoms,
        n_bad,
        reason,
    } = &e;
    let a: Vec<Attr> = vec![
        attr(py, "kind", "runaway"),
        attr(py, "round", *round),
        attr(py, "atoms", atoms.clone()),
        attr(py, "n_bad", *n_bad),
        attr(py, "reason", *reason),
    ];
    raise(py, "RunawayError", e.to_string(), &a)
}

fn rows3(a: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Vec<Vec3>> {
    let v = a.as_array();
    if v.ncols() != 3 {
        return Err(PyValueError::new_err(format!(
            "{what} must have shape (n, 3), got {:?}",
            v.shape()
        )));
    }
    Ok(v.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect())
}

fn to_array3<'py>(py: Python<'py>, v: &[Vec3]) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = v.iter().flat_map(|p| p.iter().copied()).collect();
    Array2::from_shape_vec((v.len(), 3), flat)
        .expect("shape")
        .into_pyarray(py)
}

fn pairs_array<'py>(py: Python<'py>, v: &[[u32; 2]]) -> Bound<'py, PyArray2<i64>> {
    let flat: Vec<i64> = v.iter().flat_map(|p| [p[0] as i64, p[1] as i64]).collect();
    Array2::from_shape_vec((v.len(), 2), flat)
        .expect("shape")
        .into_pyarray(py)
}

/// The validated, immutable model (see `previs.Model`).
#[pyclass(name = "Model", module = "previs._core", frozen)]
struct PyModel {
    inner: Arc<Model>,
}

#[pymethods]
impl PyModel {
    #[new]
    #[pyo3(signature = (positions, velocities, tau, bonds, desired, groups, n_groups, collide,
                        self_collide, damping, gravity, held, check_stability, friction=vec![]))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        positions: PyReadonlyArray2<'_, f64>,
        velocities: PyReadonlyArray2<'_, f64>,
        tau: f64,
        bonds: PyReadonlyArray2<'_, i64>,
        desired: Option<PyReadonlyArray1<'_, f64>>,
        groups: PyReadonlyArray1<'_, i64>,
        n_groups: usize,
        collide: Vec<(i64, i64)>,
        self_collide: Vec<(i64, i64)>,
        damping: PyReadonlyArray1<'_, f64>,
        gravity: PyReadonlyArray2<'_, f64>,
        held: PyReadonlyArray1<'_, bool>,
        check_stability: bool,
        friction: Vec<(i64, i64, f64)>,
    ) -> PyResult<Self> {
        let b = bonds.as_array();
        let spec = ModelSpec {
            positions: rows3(&positions, "positions")?,
            velocities: rows3(&velocities, "velocities")?,
            tau,
            bonds: b.rows().into_iter().map(|r| [r[0], r[1]]).collect(),
            desired: desired.map(|d| d.as_array().to_vec()),
            groups: groups.as_array().to_vec(),
            n_groups,
            collide: collide.into_iter().map(|(a, b)| [a, b]).collect(),
            self_collide,
            damping: damping.as_array().to_vec(),
            gravity: rows3(&gravity, "gravity")?,
            held: held.as_array().to_vec(),
            friction,
        };
        let inner = py.detach(|| Model::new(&spec)).map_err(|e| model_err(py, e))?;
        if check_stability {
            py.detach(|| inner.check_stability())
                .map_err(|e| model_err(py, e))?;
        }
        Ok(PyModel {
            inner: Arc::new(inner),
        })
    }

    #[getter]
    fn n_atoms(&self) -> usize {
        self.inner.n_atoms()
    }
    #[getter]
    fn n_bonds(&self) -> usize {
        self.inner.n_bonds()
    }
    #[getter]
    fn n_groups(&self) -> usize {
        self.inner.n_groups()
    }
    #[getter]
    fn tau(&self) -> f64 {
        self.inner.tau()
    }
    #[getter]
    fn bonds<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        pairs_array(py, self.inner.bonds())
    }
    #[getter]
    fn desired<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.desired().to_vec().into_pyarray(py)
    }
    #[getter]
    fn initial_positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array3(py, self.inner.initial_positions())
    }
    #[getter]
    fn initial_velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array3(py, self.inner.initial_velocities())
    }
    #[getter]
    fn groups<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        self.inner
            .groups()
            .iter()
            .map(|&g| g as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py)
    }
    #[getter]
    fn damping<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.damping().to_vec().into_pyarray(py)
    }
    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array3(py, self.inner.gravity())
    }
    #[getter]
    fn held<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        self.inner.held().to_vec().into_pyarray(py)
    }

    /// The friction coefficient between components a and b (0: none).
    fn friction(&self, a: usize, b: usize) -> PyResult<f64> {
        let g = self.inner.n_groups();
        if a >= g || b >= g {
            return Err(PyValueError::new_err(format!(
                "component index out of range 0..{g}"
            )));
        }
        Ok(self.inner.friction(a, b))
    }

    /// May atoms i and k collide under the rules?
    fn may_collide(&self, i: usize, k: usize) -> PyResult<bool> {
        let n = self.inner.n_atoms();
        if i >= n || k >= n {
            return Err(PyValueError::new_err(format!("atom index out of range 0..{n}")));
        }
        Ok(i != k && self.inner.may_collide(i, k))
    }

    /// dict(gershgorin_tau, max_tau, lambda, atom).
    fn stability<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = py.detach(|| self.inner.stability());
        let d = PyDict::new(py);
        d.set_item("gershgorin_tau", s.gershgorin_tau)?;
        d.set_item("max_tau", s.max_tau)?;
        d.set_item("lambda", s.lambda)?;
        d.set_item("atom", s.atom)?;
        Ok(d)
    }

    /// (P, 2) pairs i < k that may collide and are closer than 2 at `positions`.
    fn contacts<'py>(
        &self,
        py: Python<'py>,
        positions: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let p = rows3(&positions, "positions")?;
        if p.len() != self.inner.n_atoms() {
            return Err(PyValueError::new_err("positions must have one row per atom"));
        }
        let c = py.detach(|| self.inner.contacts(&p));
        Ok(pairs_array(py, &c))
    }
}

fn energy_dict<'py>(py: Python<'py>, e: previs_core::Energy) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("kinetic", e.kinetic)?;
    d.set_item("bond", e.bond)?;
    d.set_item("collision", e.collision)?;
    d.set_item("gravity", e.gravity)?;
    d.set_item("total", e.total())?;
    Ok(d)
}

/// The changing state of a model (see `previs.World`).
#[pyclass(name = "World", module = "previs._core")]
struct PyWorld {
    inner: World,
}

#[pymethods]
impl PyWorld {
    #[new]
    #[pyo3(signature = (model, threads=None))]
    fn new(model: &Bound<'_, PyModel>, threads: Option<usize>) -> Self {
        PyWorld {
            inner: World::with_shared(model.get().inner.clone(), threads),
        }
    }

    #[getter]
    fn round(&self) -> u64 {
        self.inner.round()
    }
    #[getter]
    fn threads(&self) -> usize {
        self.inner.threads()
    }
    #[getter]
    fn serial_rounds(&self) -> u64 {
        self.inner.serial_rounds()
    }
    #[getter]
    fn n_atoms(&self) -> usize {
        self.inner.model().n_atoms()
    }
    #[getter]
    fn tau(&self) -> f64 {
        self.inner.model().tau()
    }

    /// Compute `rounds` rounds with the GIL released, in slices of about 50 ms (each ends after
    /// the first round past its deadline, however the rounds' cost changes), checking for Ctrl-C
    /// between slices. Returns the number of rounds done.
    fn step(&mut self, py: Python<'_>, rounds: u64) -> PyResult<u64> {
        let mut done = 0u64;
        while done < rounds {
            let deadline = Instant::now() + Duration::from_millis(50);
            let inner = &mut self.inner;
            done += py
                .detach(|| inner.step_until(rounds - done, Some(deadline)))
                .map_err(|e| run_err(py, e))?;
            py.check_signals()?;
        }
        Ok(done)
    }

    /// (N, 3) float64 copy of the positions at the current round.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array3(py, self.inner.positions())
    }
    /// (N, 3) float64 copy of the velocities at the current round.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        to_array3(py, self.inner.velocities())
    }
    fn set_positions(&mut self, positions: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
        let p = rows3(&positions, "positions")?;
        self.inner.set_positions(&p);
        Ok(())
    }
    fn set_velocities(&mut self, velocities: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
        let v = rows3(&velocities, "velocities")?;
        self.inner.set_velocities(&v);
        Ok(())
    }
    fn set_round(&mut self, round: u64) {
        self.inner.set_round(round);
    }
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// Add impulses[r] to atoms[r] for the next round. Indices are checked by the caller.
    fn add_impulse(
        &mut self,
        atoms: PyReadonlyArray1<'_, i64>,
        impulses: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<()> {
        let j = rows3(&impulses, "impulses")?;
        for (&a, jj) in atoms.as_array().iter().zip(j) {
            self.inner.add_impulse(a as usize, jj);
        }
        Ok(())
    }

    /// (B, 2) bonds now in force, i < k.
    #[getter]
    fn bonds<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        pairs_array(py, self.inner.model().bonds())
    }
    /// (B,) their desired distances.
    #[getter]
    fn desired<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.model().desired().to_vec().into_pyarray(py)
    }
    /// Replace the bonds; desired distances default to the current distances.
    #[pyo3(signature = (bonds, desired=None))]
    fn set_bonds(
        &mut self,
        py: Python<'_>,
        bonds: PyReadonlyArray2<'_, i64>,
        desired: Option<PyReadonlyArray1<'_, f64>>,
    ) -> PyResult<()> {
        let b: Vec<[i64; 2]> = bonds
            .as_array()
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1]])
            .collect();
        let d = desired.map(|d| d.as_array().to_vec());
        self.inner
            .set_bonds(&b, d.as_deref())
            .map_err(|e| model_err(py, e))
    }

    /// dict(kinetic, bond, collision, gravity, total) at the current round.
    fn energy<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let w = &self.inner;
        let e = py.detach(|| w.model().energy(w.positions(), w.velocities()));
        energy_dict(py, e)
    }
    /// (3,) total momentum.
    fn momentum<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        previs_core::momentum(self.inner.velocities())
            .to_vec()
            .into_pyarray(py)
    }
    /// Profiling hooks for the benchmarks (not part of the public API): time the phases of the
    /// following rounds; see `profile`.
    fn set_profiling(&mut self, on: bool) {
        self.inner.set_profiling(on);
    }
    /// dict of the phase counters since `set_profiling(True)`: seconds for search, bonds,
    /// collisions, integration, friction; rounds, rebuilds and terms evaluated.
    fn profile<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self.inner.profile();
        let d = PyDict::new(py);
        d.set_item("rounds", p.rounds)?;
        d.set_item("search_s", p.search_s)?;
        d.set_item("bonds_s", p.bonds_s)?;
        d.set_item("collisions_s", p.collisions_s)?;
        d.set_item("integration_s", p.integration_s)?;
        d.set_item("friction_s", p.friction_s)?;
        d.set_item("rebuilds", p.rebuilds)?;
        d.set_item("bond_terms", p.bond_terms)?;
        d.set_item("list_terms", p.list_terms)?;
        d.set_item("contact_pairs", p.contact_terms)?;
        Ok(d)
    }
    /// The Verlet skin of the collision list (tuning hook).
    #[getter]
    fn skin(&self) -> f64 {
        self.inner.skin()
    }
    fn set_skin(&mut self, skin: f64) -> PyResult<()> {
        if !(skin.is_finite() && skin >= 0.0) {
            return Err(PyValueError::new_err("skin must be finite and >= 0"));
        }
        self.inner.set_skin(skin);
        Ok(())
    }
    /// Use the AVX2 build of the round and the list where available (default) or the portable one.
    fn set_simd(&mut self, on: bool) {
        self.inner.set_simd(on);
    }
    /// Use the AVX-512 builds of the list and the round where available (default) or stop at AVX2.
    fn set_wide(&mut self, on: bool) {
        self.inner.set_wide(on);
    }
    /// (P, 2) colliding pairs at the current round.
    fn contacts<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i64>> {
        let w = &self.inner;
        let c = py.detach(|| w.model().contacts(w.positions()));
        pairs_array(py, &c)
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyModel>()?;
    m.add_class::<PyWorld>()?;
    m.add("RUNAWAY_COORDINATE", previs_core::world::RUNAWAY_COORDINATE)?;
    // The build of the round this CPU runs ("avx512", "avx2", "portable"), for benchmark records.
    m.add("SIMD_BUILD", previs_core::simd_build())?;
    Ok(())
}
