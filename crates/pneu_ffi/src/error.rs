//! Return codes, the thread-local last-error message and the guard every entry point runs
//! its body in (unwinds caught, failures turned into a code and a message).
//!
//! The message lives in a fixed thread-local buffer and is formatted into it in place, so
//! that setting it never allocates: a step function that refuses a null pointer or an
//! out-of-range voltage stays allocation-free on its error path too.

use std::cell::{Cell, RefCell};
use std::ffi::{c_char, c_int};
use std::fmt::{self, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};

use pneu_core::ParameterError;

/// Success.
pub const PNEU_OK: c_int = 0;
/// A pointer argument was NULL (nothing was dereferenced, nothing changed).
pub const PNEU_ERR_NULL: c_int = -1;
/// An argument is malformed: a name that is not UTF-8, a buffer of the wrong length, a
/// checkpoint with a wrong tag, a controller code that is not an integer.
pub const PNEU_ERR_ARGUMENT: c_int = -2;
/// An unknown name: config field, gain preset or controller kind (the message lists the
/// valid ones).
pub const PNEU_ERR_FIELD: c_int = -3;
/// A value outside its domain (a parameter, gain, period, initial state or voltage; the
/// message names the field, the value and what is allowed). Nothing was changed.
pub const PNEU_ERR_RANGE: c_int = -4;
/// The plant state went non-finite or non-physical during a step; the step was undone.
pub const PNEU_ERR_NON_FINITE: c_int = -5;
/// An internal error (a Rust panic) was caught at the boundary. The handle involved may be
/// inconsistent: free it and build a new one.
pub const PNEU_ERR_PANIC: c_int = -6;

/// Capacity of the message buffer, bytes (longer messages are truncated).
const MESSAGE_CAP: usize = 512;

thread_local! {
    // Const-initialised and without a destructor: first use neither allocates nor
    // registers a thread-exit hook.
    static MESSAGE: RefCell<[u8; MESSAGE_CAP]> = const { RefCell::new([0; MESSAGE_CAP]) };
    static CODE: Cell<c_int> = const { Cell::new(PNEU_OK) };
}

/// A failure already recorded (code and message set); carries the code to return.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Failure(pub c_int);

/// Writes into the message buffer, keeping one byte for the terminating NUL and cutting at
/// a character boundary.
struct Truncating<'a> {
    buf: &'a mut [u8; MESSAGE_CAP],
    len: usize,
}

impl Write for Truncating<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let room = MESSAGE_CAP - 1 - self.len;
        let mut take = s.len().min(room);
        while !s.is_char_boundary(take) {
            take -= 1;
        }
        if let (Some(dst), Some(src)) = (
            self.buf.get_mut(self.len..self.len + take),
            s.as_bytes().get(..take),
        ) {
            dst.copy_from_slice(src);
            self.len += take;
        }
        Ok(())
    }
}

/// Records a failure: `code` and the formatted message. Never allocates.
pub fn fail(code: c_int, message: fmt::Arguments<'_>) -> Failure {
    CODE.with(|c| c.set(code));
    MESSAGE.with(|m| {
        // A re-entrant borrow could only come from a panic inside formatting; keep the
        // old text then rather than panic again.
        if let Ok(mut buf) = m.try_borrow_mut() {
            let mut w = Truncating {
                buf: &mut buf,
                len: 0,
            };
            let _ = w.write_fmt(message);
            let end = w.len;
            if let Some(nul) = buf.get_mut(end) {
                *nul = 0;
            }
        }
    });
    Failure(code)
}

/// A null pointer argument called `what`.
pub(crate) fn null(what: &str) -> Failure {
    fail(
        PNEU_ERR_NULL,
        format_args!("{what} is NULL: a valid pointer is required"),
    )
}

/// A parameter error, as `code` (`PNEU_ERR_RANGE` or `PNEU_ERR_FIELD`).
pub(crate) fn parameter(code: c_int, e: &ParameterError) -> Failure {
    fail(code, format_args!("{e}"))
}

fn record_panic() {
    fail(
        PNEU_ERR_PANIC,
        format_args!(
            "internal error: a panic was caught at the C boundary (please report it); free the handle involved"
        ),
    );
}

/// Runs an entry point that returns a status code: `Ok` is `PNEU_OK`, a failure its code,
/// an unwind `PNEU_ERR_PANIC`.
pub(crate) fn status(body: impl FnOnce() -> Result<(), Failure>) -> c_int {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => PNEU_OK,
        Ok(Err(Failure(code))) => code,
        Err(_) => {
            record_panic();
            PNEU_ERR_PANIC
        }
    }
}

/// Runs an entry point that returns a value: a failure or an unwind returns `fallback`
/// (NULL for constructors) with the code and message recorded.
pub(crate) fn value<T>(fallback: T, body: impl FnOnce() -> Result<T, Failure>) -> T {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(v)) => v,
        Ok(Err(Failure(_))) => fallback,
        Err(_) => {
            record_panic();
            fallback
        }
    }
}

/// The message of the last failure recorded on the calling thread, as Rust text (for
/// crates built on this one, such as the FMU's, which pass it to their host's logger).
pub fn last_message() -> String {
    MESSAGE.with(|m| match m.try_borrow() {
        Ok(buf) => {
            let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
            String::from_utf8_lossy(buf.get(..end).unwrap_or(&[])).into_owned()
        }
        Err(_) => String::new(),
    })
}

/// The message of the last failed call on the calling thread, NUL-terminated UTF-8 (empty
/// if no call has failed on this thread). Successful calls leave it unchanged. The pointer
/// stays valid for the life of the thread; its text is overwritten by the next failing
/// call on the same thread, so copy it before calling again. Never NULL; thread-safe.
#[no_mangle]
pub extern "C" fn pneu_last_error() -> *const c_char {
    MESSAGE.with(|m| m.as_ptr().cast::<c_char>().cast_const())
}

/// The code of the last failed call on the calling thread (`PNEU_OK` if none has failed):
/// what a constructor that returned NULL failed on. Successful calls leave it unchanged.
#[no_mangle]
pub extern "C" fn pneu_last_error_code() -> c_int {
    CODE.with(|c| c.get())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::CStr;

    fn last() -> String {
        // SAFETY: pneu_last_error returns a NUL-terminated buffer owned by this thread.
        unsafe { CStr::from_ptr(pneu_last_error()) }
            .to_str()
            .unwrap()
            .to_owned()
    }

    #[test]
    fn long_messages_are_truncated_at_a_character_boundary() {
        let long = "é".repeat(400);
        fail(PNEU_ERR_ARGUMENT, format_args!("{long}"));
        let m = last();
        assert_eq!(m.len(), MESSAGE_CAP - 2, "255 two-byte characters");
        assert!(m.chars().all(|c| c == 'é'));
        fail(PNEU_ERR_NULL, format_args!("short"));
        assert_eq!(last(), "short");
        assert_eq!(pneu_last_error_code(), PNEU_ERR_NULL);
    }

    #[test]
    fn a_panic_becomes_a_code() {
        let rc = status(|| -> Result<(), Failure> { std::panic::panic_any(1) });
        assert_eq!(rc, PNEU_ERR_PANIC);
        assert!(last().contains("panic"));
        let v = value(7, || -> Result<i32, Failure> { std::panic::panic_any(1) });
        assert_eq!(v, 7);
    }
}
