//! The Python exceptions of the bindings and the conversion of core errors into them,
//! and the helper that runs long core work with the GIL released and Ctrl-C honoured.

use pneu_core as core;
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, RecvTimeoutError};
use std::time::Duration;

create_exception!(
    _core,
    ParameterError,
    PyValueError,
    "A parameter, gain or input outside its domain; `.field`, `.value` and `.allowed` say which and what is allowed."
);
create_exception!(
    _core,
    MeasurementError,
    PyValueError,
    "A strict-mode controller was fed an unusable measurement; `.fault` holds the flags."
);
create_exception!(
    _core,
    SimulationError,
    PyRuntimeError,
    "A run that went non-finite or non-physical; `.time` (s) and `.signal` say where."
);

pub(crate) fn parameter_error(py: Python<'_>, e: &core::ParameterError) -> PyErr {
    let err = ParameterError::new_err(e.to_string());
    let value = err.value(py);
    let _ = value.setattr("field", e.field.as_str());
    let _ = value.setattr("value", e.value.as_str());
    let _ = value.setattr("allowed", e.allowed.as_str());
    err
}

pub(crate) fn simulation_error(
    py: Python<'_>,
    e: &core::SimulationError,
    run: Option<usize>,
) -> PyErr {
    let msg = match run {
        Some(i) => format!("run {i}: {e}"),
        None => e.to_string(),
    };
    let err = SimulationError::new_err(msg);
    let value = err.value(py);
    let _ = value.setattr("time", e.time());
    let _ = value.setattr("signal", e.signal());
    let _ = value.setattr("run", run);
    err
}

/// Runs `work` on a helper thread while this thread waits with the GIL released, waking
/// every 50 ms to check for a pending signal with the GIL held (`Python::check_signals`
/// runs the handlers on the main thread). On Ctrl-C the work's cancel flag is set, the
/// work stops within a few hundred control steps, and the `KeyboardInterrupt` is raised.
pub(crate) fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&AtomicBool) -> T + Send,
) -> PyResult<T> {
    let cancel = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let (tx, rx) = channel::<()>();
        let flag = &cancel;
        let handle = std::thread::Builder::new()
            .name("pneumri-run".into())
            .spawn_scoped(scope, move || {
                let out = work(flag);
                let _ = tx.send(());
                out
            })
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start a run thread: {e}")))?;
        let mut rx = Some(rx);
        loop {
            let waiting = rx.take();
            let (back, finished) = py.detach(move || match waiting {
                Some(r) => {
                    let got = r.recv_timeout(Duration::from_millis(50));
                    let done = !matches!(got, Err(RecvTimeoutError::Timeout));
                    (Some(r), done)
                }
                None => (None, true),
            });
            rx = back;
            if finished {
                break;
            }
            if let Err(e) = py.check_signals() {
                cancel.store(true, Ordering::Relaxed);
                let _ = py.detach(move || handle.join());
                return Err(e);
            }
        }
        py.detach(move || handle.join())
            .map_err(|_| PyRuntimeError::new_err("a run thread panicked (a pneumri bug)"))
    })
}

pub(crate) fn to_py(py: Python<'_>, e: &core::PneuError, run: Option<usize>) -> PyErr {
    match e {
        core::PneuError::Parameter(p) => {
            let err = parameter_error(py, p);
            if let Some(i) = run {
                let _ = err.value(py).setattr("run", i);
            }
            err
        }
        core::PneuError::Simulation(s) => simulation_error(py, s, run),
        core::PneuError::Interrupted { .. } => {
            pyo3::exceptions::PyKeyboardInterrupt::new_err(e.to_string())
        }
    }
}
