//! Python bindings (`video2stl._core`): thin wrappers that validate arguments, borrow numpy
//! buffers without copying where they are contiguous float64, release the GIL around the
//! kernels and hand owned results to numpy without a copy. Every [`Error`] becomes a
//! `ValueError`, `KeyError` or `TypeError`; nothing panics across the boundary.

use std::collections::BTreeMap;

use numpy::ndarray::{ArrayD, Axis, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyKeyError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};

use crate::batch::{self, Dims};
use crate::error::Error;
use crate::formula::{Bound as FBound, Formula, Node, TemporalOp};
use crate::monitor::RollingMonitor;
use crate::prefix::{Backbone, PrefixMonitor};
use crate::program::{Program, Semantics};
use crate::smooth;

fn to_py(py: Python<'_>, e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Parse { position, token, .. } => {
            let made = py
                .import("video2stl.errors")
                .and_then(|m| m.getattr("ParseError"))
                .and_then(|cls| cls.call1((msg.clone(), position, token)));
            match made {
                Ok(obj) => PyErr::from_value(obj),
                Err(_) => PyValueError::new_err(msg),
            }
        }
        Error::UnboundParameter { .. } | Error::UnknownPredicate { .. } => PyKeyError::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

trait IntoPyResult<T> {
    fn py_err(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for crate::error::Result<T> {
    fn py_err(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}

/// A float array read as float64: borrowed when already C-contiguous float64, else copied in
/// logical (row-major) order.
struct Floats<'py> {
    borrowed: Option<PyReadonlyArrayDyn<'py, f64>>,
    owned: Vec<f64>,
    shape: Vec<usize>,
}

impl Floats<'_> {
    fn slice(&self) -> &[f64] {
        match &self.borrowed {
            Some(a) => a.as_slice().unwrap_or(&[]),
            None => &self.owned,
        }
    }
}

fn floats<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Floats<'py>> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        let r = a
            .try_readonly()
            .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
        let shape = r.shape().to_vec();
        if r.is_c_contiguous() && r.as_slice().is_ok() {
            return Ok(Floats {
                borrowed: Some(r),
                owned: Vec::new(),
                shape,
            });
        }
        let owned = r.as_array().iter().copied().collect();
        return Ok(Floats {
            borrowed: None,
            owned,
            shape,
        });
    }
    if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
        let r = a
            .try_readonly()
            .map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
        return Ok(Floats {
            borrowed: None,
            owned: r.as_array().iter().map(|&v| f64::from(v)).collect(),
            shape: r.shape().to_vec(),
        });
    }
    let dtype = obj
        .getattr("dtype")
        .map(|d| d.to_string())
        .unwrap_or_else(|_| obj.get_type().to_string());
    Err(PyTypeError::new_err(format!(
        "{what} must be a float32 or float64 numpy array, got {dtype}"
    )))
}

fn owned_array(py: Python<'_>, data: Vec<f64>, shape: &[usize]) -> PyResult<Py<PyAny>> {
    let arr = ArrayD::from_shape_vec(IxDyn(shape), data).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(arr.into_pyarray(py).into_any().unbind())
}

fn params_map(params: Option<&Bound<'_, PyDict>>) -> PyResult<BTreeMap<String, u64>> {
    let mut out = BTreeMap::new();
    if let Some(d) = params {
        for (k, v) in d.iter() {
            let name: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("parameter names must be str, got {k}")))?;
            let not_an_integer = || PyTypeError::new_err(format!("parameter {name:?} must be an integer, got {v}"));
            if v.is_instance_of::<pyo3::types::PyBool>() {
                return Err(not_an_integer());
            }
            // Python and numpy integers alike, through `__index__`.
            let int = d
                .py()
                .import("operator")?
                .call_method1("index", (&v,))
                .map_err(|_| not_an_integer())?;
            // Bounds are the same non-negative 64-bit integers a formula's text may spell out.
            let value: u64 = int.extract().map_err(|_| {
                let message = if int.lt(0).unwrap_or(false) {
                    Error::InvalidParameter {
                        name: name.clone(),
                        value: v.to_string(),
                    }
                    .to_string()
                } else {
                    format!(
                        "parameter {name:?} = {v} is out of range: bounds are at most {}",
                        u64::MAX
                    )
                };
                PyValueError::new_err(message)
            })?;
            out.insert(name, value);
        }
    }
    Ok(out)
}

const SEMANTICS_EXPECTED: &str = "'hard', Hard() or a Boltzmann(beta=...) object";

fn semantics(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Semantics> {
    let Some(obj) = obj else { return Ok(Semantics::Hard) };
    if let Ok(s) = obj.cast::<PyString>() {
        let s = s.to_str()?;
        if s == "hard" {
            return Ok(Semantics::Hard);
        }
        return Err(PyValueError::new_err(format!(
            "semantics must be {SEMANTICS_EXPECTED}, got {s:?}"
        )));
    }
    let hard = obj.py().import("video2stl.semantics")?.getattr("Hard")?;
    if obj.is(&hard) || obj.is_instance(&hard)? {
        return Ok(Semantics::Hard);
    }
    let get = |name: &str| -> PyResult<f64> {
        obj.getattr(name).and_then(|v| v.extract::<f64>()).map_err(|_| {
            PyTypeError::new_err(format!(
                "semantics must be {SEMANTICS_EXPECTED}; {obj} has no float attribute {name:?}"
            ))
        })
    };
    Semantics::smooth(get("beta_bool")?, get("beta_temporal")?).map_err(|e| PyValueError::new_err(e.to_string()))
}

fn mask_vec(mask: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Vec<bool>>> {
    let Some(m) = mask else { return Ok(None) };
    if m.is_none() {
        return Ok(None);
    }
    if let Ok(a) = m.cast::<PyArrayDyn<bool>>() {
        let r = a
            .try_readonly()
            .map_err(|e| PyValueError::new_err(format!("mask: {e}")))?;
        if r.ndim() != 1 {
            return Err(PyValueError::new_err(format!(
                "mask has shape {:?}, expected [num_envs]",
                r.shape()
            )));
        }
        return Ok(Some(r.as_array().iter().copied().collect()));
    }
    m.extract::<Vec<bool>>().map(Some).map_err(|_| {
        PyTypeError::new_err(format!(
            "mask must be a bool array of shape [num_envs] or None, got {}",
            m.get_type()
        ))
    })
}

fn canonical_column(py: Python<'_>, name: &str) -> PyResult<String> {
    match crate::parser::parse(name).py_err(py)? {
        Node::Pred { name, args } => Ok(Node::atom_text(&name, &args)),
        other => Err(PyValueError::new_err(format!(
            "predicate column {name:?} is not an atom (parsed as {other})"
        ))),
    }
}

fn columns_for(py: Python<'_>, formulas: &[Formula], predicates: Option<Vec<String>>) -> PyResult<Vec<String>> {
    match predicates {
        Some(names) => names.iter().map(|n| canonical_column(py, n)).collect(),
        None => {
            let mut cols: Vec<String> = Vec::new();
            for f in formulas {
                for p in f.predicates() {
                    if !cols.contains(&p) {
                        cols.push(p);
                    }
                }
            }
            Ok(cols)
        }
    }
}

fn formula_arg(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    params: &BTreeMap<String, u64>,
    index: usize,
) -> PyResult<Formula> {
    if let Ok(f) = obj.cast::<PyFormula>() {
        return f.get().inner.bind(params).py_err(py);
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Formula::parse(s.to_str()?, params).py_err(py);
    }
    Err(PyTypeError::new_err(format!(
        "formula {index} must be a Formula or str, got {}",
        obj.get_type()
    )))
}

/// What `Formula.__reduce__` returns: `parse` and its arguments.
type Reduced<'py> = (Bound<'py, PyAny>, (String, BTreeMap<String, u64>));

/// A parsed STL formula.
#[pyclass(name = "Formula", module = "video2stl._core", frozen, eq, hash)]
#[derive(Clone, PartialEq, Eq, Hash)]
struct PyFormula {
    inner: Formula,
}

fn bound_obj<'py>(py: Python<'py>, b: &FBound) -> PyResult<Bound<'py, PyAny>> {
    Ok(match b {
        FBound::Lit(v) => v.into_pyobject(py)?.into_any(),
        FBound::Sym { name, .. } => name.into_pyobject(py)?.into_any(),
    })
}

fn tree_obj<'py>(py: Python<'py>, n: &Node) -> PyResult<Bound<'py, PyAny>> {
    let items: Vec<Bound<'py, PyAny>> = match n {
        Node::Pred { name, args } => vec![
            "pred".into_pyobject(py)?.into_any(),
            name.into_pyobject(py)?.into_any(),
            PyTuple::new(py, args)?.into_any(),
        ],
        Node::Not(c) => vec!["not".into_pyobject(py)?.into_any(), tree_obj(py, c)?],
        Node::And(cs) | Node::Or(cs) => {
            let tag = if matches!(n, Node::And(_)) { "and" } else { "or" };
            let kids = cs.iter().map(|c| tree_obj(py, c)).collect::<PyResult<Vec<_>>>()?;
            vec![tag.into_pyobject(py)?.into_any(), PyTuple::new(py, kids)?.into_any()]
        }
        Node::Implies(l, r) => vec![
            "implies".into_pyobject(py)?.into_any(),
            tree_obj(py, l)?,
            tree_obj(py, r)?,
        ],
        Node::Temporal { op, lo, hi, child } => {
            let tag = match op {
                TemporalOp::Eventually => "F",
                TemporalOp::Always => "G",
            };
            vec![
                tag.into_pyobject(py)?.into_any(),
                bound_obj(py, lo)?,
                bound_obj(py, hi)?,
                tree_obj(py, child)?,
            ]
        }
    };
    Ok(PyTuple::new(py, items)?.into_any())
}

#[pymethods]
impl PyFormula {
    fn __str__(&self) -> String {
        self.inner.to_string()
    }

    fn __repr__(&self) -> String {
        let params = self.inner.params();
        if params.is_empty() {
            format!("Formula({:?})", self.inner.to_string())
        } else {
            let kv: Vec<String> = params.iter().map(|(k, v)| format!("{k:?}: {v}")).collect();
            format!("Formula({:?}, params={{{}}})", self.inner.to_string(), kv.join(", "))
        }
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Reduced<'py>> {
        let parse = py.import("video2stl._core")?.getattr("parse")?;
        Ok((parse, (self.inner.to_string(), self.inner.params())))
    }

    /// Future steps the formula needs: `span(F_[a,b] g) = b + span(g)`.
    #[getter]
    fn span(&self, py: Python<'_>) -> PyResult<u64> {
        self.inner.span().py_err(py)
    }

    /// Distinct atoms as canonical text, in order of first appearance.
    #[getter]
    fn predicates(&self) -> Vec<String> {
        self.inner.predicates()
    }

    /// Values bound to symbolic bounds.
    #[getter]
    fn params(&self) -> BTreeMap<String, u64> {
        self.inner.params()
    }

    /// Symbolic bound names in order of first appearance.
    #[getter]
    fn symbols(&self) -> Vec<String> {
        self.inner.symbols()
    }

    /// A copy with the given symbols (re)bound.
    fn bind(&self, py: Python<'_>, params: &Bound<'_, PyDict>) -> PyResult<PyFormula> {
        Ok(PyFormula {
            inner: self.inner.bind(&params_map(Some(params))?).py_err(py)?,
        })
    }

    /// The tree as nested tuples.
    fn tree<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        tree_obj(py, self.inner.root())
    }
}

/// Parses formula text, binding symbolic bounds from `params`; at most 256 operators deep.
#[pyfunction]
#[pyo3(signature = (text, params=None))]
fn parse(py: Python<'_>, text: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<PyFormula> {
    Ok(PyFormula {
        inner: Formula::parse(text, &params_map(params)?).py_err(py)?,
    })
}

/// A bank of formulas compiled against one predicate-column order.
#[pyclass(name = "Bank", module = "video2stl._core", frozen)]
struct PyBank {
    formulas: Vec<Formula>,
    program: Program,
}

fn signal_dims(shape: &[usize]) -> PyResult<(Dims, bool)> {
    match *shape {
        [t, p] => Ok((
            Dims {
                envs: 1,
                time: t,
                preds: p,
            },
            false,
        )),
        [b, t, p] => Ok((
            Dims {
                envs: b,
                time: t,
                preds: p,
            },
            true,
        )),
        _ => Err(PyValueError::new_err(format!(
            "margins has shape {shape:?}, expected [T, P] or [B, T, P]"
        ))),
    }
}

impl PyBank {
    fn run(&self, py: Python<'_>, x: &Bound<'_, PyAny>, sem: Semantics, window: Option<usize>) -> PyResult<Py<PyAny>> {
        let xs = floats(x, "margins")?;
        let (d, batched) = signal_dims(&xs.shape)?;
        let prog = &self.program;
        let data = xs.slice();
        let out = py
            .detach(|| match window {
                None => batch::robustness(prog, data, d, sem),
                Some(h) => batch::rolling(prog, data, d, h, sem),
            })
            .py_err(py)?;
        let nf = prog.num_outputs();
        if batched {
            owned_array(py, out, &[d.envs, d.time, nf])
        } else {
            owned_array(py, out, &[d.time, nf])
        }
    }
}

fn window_arg(window: i64) -> PyResult<usize> {
    usize::try_from(window).map_err(|_| PyValueError::new_err(format!("window must be >= 0, got {window}")))
}

#[pymethods]
impl PyBank {
    #[new]
    #[pyo3(signature = (formulas, predicates=None, params=None))]
    fn new(
        py: Python<'_>,
        formulas: &Bound<'_, PyAny>,
        predicates: Option<Vec<String>>,
        params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let params = params_map(params)?;
        let mut fs = Vec::new();
        for (i, item) in formulas.try_iter()?.enumerate() {
            fs.push(formula_arg(py, &item?, &params, i)?);
        }
        let cols = columns_for(py, &fs, predicates)?;
        let program = Program::compile(&fs, &cols).py_err(py)?;
        Ok(PyBank { formulas: fs, program })
    }

    /// Column order of the margin arrays.
    #[getter]
    fn predicates(&self) -> Vec<String> {
        self.program.columns().to_vec()
    }

    /// The formulas, in output order.
    #[getter]
    fn formulas(&self) -> Vec<PyFormula> {
        self.formulas.iter().map(|f| PyFormula { inner: f.clone() }).collect()
    }

    /// Each formula's span.
    #[getter]
    fn spans(&self, py: Python<'_>) -> PyResult<Vec<u64>> {
        self.formulas.iter().map(|f| f.span().py_err(py)).collect()
    }

    fn __len__(&self) -> usize {
        self.formulas.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Bank({} formulas over {:?})",
            self.formulas.len(),
            self.program.columns()
        )
    }

    /// Full robustness signal: `[T, P]` → `[T, F]`, `[B, T, P]` → `[B, T, F]`.
    #[pyo3(signature = (x, semantics=None))]
    fn robustness(
        &self,
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        semantics: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Py<PyAny>> {
        let sem = crate::python::semantics(semantics)?;
        self.run(py, x, sem, None)
    }

    /// Rolling-window robustness with local horizon `window` (paper Sec. 4.6.1).
    #[pyo3(signature = (x, window, semantics=None))]
    fn rolling(
        &self,
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        window: i64,
        semantics: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Py<PyAny>> {
        let sem = crate::python::semantics(semantics)?;
        self.run(py, x, sem, Some(window_arg(window)?))
    }
}

fn margins_2d<'py>(x: &Bound<'py, PyAny>, envs: usize, preds: usize) -> PyResult<Floats<'py>> {
    let xs = floats(x, "margins")?;
    if xs.shape != [envs, preds] {
        return Err(PyValueError::new_err(format!(
            "margins has shape {:?}, expected [{envs}, {preds}] (num_envs, predicates)",
            xs.shape
        )));
    }
    Ok(xs)
}

/// Online trailing-window monitor over a bank.
#[pyclass(name = "RollingMonitor", module = "video2stl._core")]
struct PyRollingMonitor {
    inner: RollingMonitor,
}

#[pymethods]
impl PyRollingMonitor {
    #[new]
    #[pyo3(signature = (bank, num_envs, window, semantics=None))]
    fn new(
        py: Python<'_>,
        bank: &Bound<'_, PyBank>,
        num_envs: i64,
        window: i64,
        semantics: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let envs = usize::try_from(num_envs)
            .map_err(|_| PyValueError::new_err(format!("num_envs must be >= 1, got {num_envs}")))?;
        let sem = crate::python::semantics(semantics)?;
        let inner = RollingMonitor::new(bank.get().program.clone(), envs, window_arg(window)?, sem).py_err(py)?;
        Ok(PyRollingMonitor { inner })
    }

    /// Appends one sample per env (`[B, P]`) and returns the rolling robustness `[B, F]`.
    fn push(&mut self, py: Python<'_>, margins: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        let (b, p) = (self.inner.num_envs(), self.inner.program().columns().len());
        let xs = margins_2d(margins, b, p)?;
        let data = xs.slice();
        let inner = &mut self.inner;
        let out = py.detach(|| inner.push(data)).py_err(py)?;
        let nf = self.inner.program().num_outputs();
        owned_array(py, out, &[b, nf])
    }

    /// Starts the chosen envs over (all for `None`).
    #[pyo3(signature = (mask=None))]
    fn reset(&mut self, py: Python<'_>, mask: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let m = mask_vec(mask)?;
        self.inner.reset(m.as_deref()).py_err(py)
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    #[getter]
    fn window(&self) -> usize {
        self.inner.window()
    }

    #[getter]
    fn num_formulas(&self) -> usize {
        self.inner.program().num_outputs()
    }

    #[getter]
    fn predicates(&self) -> Vec<String> {
        self.inner.program().columns().to_vec()
    }

    /// Samples pushed since each env's last reset.
    #[getter]
    fn steps(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let v: Vec<i64> = self.inner.steps().iter().map(|&s| s as i64).collect();
        Ok(numpy::ndarray::Array1::from(v).into_pyarray(py).into_any().unbind())
    }
}

/// Causal progress monitor over a nested-sequence backbone (paper Sec. 4.6.2).
#[pyclass(name = "PrefixMonitor", module = "video2stl._core")]
struct PyPrefixMonitor {
    inner: PrefixMonitor,
    formula: Formula,
}

#[pymethods]
impl PyPrefixMonitor {
    /// Builds a monitor from a backbone formula; `predicates` gives the column order of the
    /// margins passed to `step` (the formula's own predicates when `None`).
    #[staticmethod]
    #[pyo3(signature = (formula, num_envs, predicates=None, params=None))]
    fn from_formula(
        py: Python<'_>,
        formula: &Bound<'_, PyAny>,
        num_envs: i64,
        predicates: Option<Vec<String>>,
        params: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let f = formula_arg(py, formula, &params_map(params)?, 0)?;
        let envs = usize::try_from(num_envs)
            .map_err(|_| PyValueError::new_err(format!("num_envs must be >= 1, got {num_envs}")))?;
        let cols = columns_for(py, std::slice::from_ref(&f), predicates)?;
        let backbone = Backbone::from_formula(&f, &cols).py_err(py)?;
        Ok(PyPrefixMonitor {
            inner: PrefixMonitor::new(backbone, envs).py_err(py)?,
            formula: f,
        })
    }

    /// Consumes one sample per env (`[B, P]`) and returns the progress reward `[B]`.
    fn step(&mut self, py: Python<'_>, margins: &Bound<'_, PyAny>) -> PyResult<Py<PyAny>> {
        let (b, p) = (self.inner.num_envs(), self.inner.columns().len());
        let xs = margins_2d(margins, b, p)?;
        let data = xs.slice();
        let inner = &mut self.inner;
        let out = py.detach(|| inner.step(data)).py_err(py)?;
        owned_array(py, out, &[b])
    }

    /// Starts the chosen envs over (all for `None`).
    #[pyo3(signature = (mask=None))]
    fn reset(&mut self, py: Python<'_>, mask: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        let m = mask_vec(mask)?;
        self.inner.reset(m.as_deref()).py_err(py)
    }

    /// Furthest stage `b_t` reached by each env.
    #[getter]
    fn stage(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let v: Vec<i64> = self.inner.stages().iter().map(|&s| s as i64).collect();
        Ok(numpy::ndarray::Array1::from(v).into_pyarray(py).into_any().unbind())
    }

    /// Steps since each env's last reset.
    #[getter]
    fn steps(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let v: Vec<i64> = self.inner.steps().iter().map(|&s| s as i64).collect();
        Ok(numpy::ndarray::Array1::from(v).into_pyarray(py).into_any().unbind())
    }

    #[getter]
    fn num_stages(&self) -> usize {
        self.inner.num_stages()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    #[getter]
    fn predicates(&self) -> Vec<String> {
        self.inner.columns().to_vec()
    }

    #[getter]
    fn formula(&self) -> PyFormula {
        PyFormula {
            inner: self.formula.clone(),
        }
    }
}

fn reduce(
    py: Python<'_>,
    z: &Bound<'_, PyAny>,
    beta: f64,
    axis: i64,
    f: fn(&[f64], f64) -> f64,
) -> PyResult<Py<PyAny>> {
    if !(beta.is_finite() && beta > 0.0) {
        return Err(PyValueError::new_err(format!(
            "beta must be a finite number > 0, got {beta}"
        )));
    }
    let zs = match floats(z, "z") {
        Ok(zs) => zs,
        Err(_) => {
            // Anything numpy reads as numbers (lists, integer or bool arrays, scalars) works.
            let converted = py
                .import("numpy")?
                .call_method1("asarray", (z, "float64"))
                .map_err(|e| PyTypeError::new_err(format!("z must be an array of numbers: {e}")))?;
            floats(&converted, "z")?
        }
    };
    let nd = zs.shape.len() as i64;
    if nd == 0 {
        return Err(PyValueError::new_err("z must have at least one dimension"));
    }
    let ax = if axis < 0 { axis + nd } else { axis };
    if !(0..nd).contains(&ax) {
        return Err(PyValueError::new_err(format!(
            "axis {axis} is out of bounds for an array of {nd} dimensions"
        )));
    }
    let data = zs.slice();
    if let Some(i) = data.iter().position(|v| v.is_nan()) {
        return Err(PyValueError::new_err(format!("z contains NaN at flat index {i}")));
    }
    let view = numpy::ndarray::ArrayViewD::from_shape(IxDyn(&zs.shape), data)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let out = py.detach(|| view.map_axis(Axis(ax as usize), |lane| f(&lane.to_vec(), beta)));
    Ok(out.into_pyarray(py).into_any().unbind())
}

/// Sign-preserving soft minimum along `axis` (paper Sec. 4.5).
#[pyfunction]
#[pyo3(signature = (z, beta, axis=-1), text_signature = "(z, beta, axis=-1)")]
fn smin_sp(py: Python<'_>, z: &Bound<'_, PyAny>, beta: f64, axis: i64) -> PyResult<Py<PyAny>> {
    reduce(py, z, beta, axis, smooth::smin_sp)
}

/// Sign-preserving soft maximum along `axis` (paper Sec. 4.5).
#[pyfunction]
#[pyo3(signature = (z, beta, axis=-1), text_signature = "(z, beta, axis=-1)")]
fn smax_sp(py: Python<'_>, z: &Bound<'_, PyAny>, beta: f64, axis: i64) -> PyResult<Py<PyAny>> {
    reduce(py, z, beta, axis, smooth::smax_sp)
}

/// Sets the size of the kernel thread pool.
#[pyfunction]
fn set_num_threads(py: Python<'_>, n: i64) -> PyResult<()> {
    let n = usize::try_from(n).map_err(|_| PyValueError::new_err(format!("num_threads must be >= 1, got {n}")))?;
    crate::pool::set_num_threads(n).py_err(py)
}

/// The size of the kernel thread pool.
#[pyfunction]
fn get_num_threads(py: Python<'_>) -> PyResult<usize> {
    crate::pool::num_threads().py_err(py)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyFormula>()?;
    m.add_class::<PyBank>()?;
    m.add_class::<PyRollingMonitor>()?;
    m.add_class::<PyPrefixMonitor>()?;
    m.add_function(wrap_pyfunction!(parse, m)?)?;
    m.add_function(wrap_pyfunction!(smin_sp, m)?)?;
    m.add_function(wrap_pyfunction!(smax_sp, m)?)?;
    m.add_function(wrap_pyfunction!(set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(get_num_threads, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
