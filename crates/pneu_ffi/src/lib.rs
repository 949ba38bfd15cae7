//! # pneu_ffi
//!
//! The C ABI of `pneu_core` for hosts that run the control loop in C or C++ (a PREEMPT_RT
//! process, an EtherCAT master, a Simulink S-function, a ros2_control hardware interface).
//! The header `include/pneumri.h` is generated from this crate by cbindgen
//! (`cbindgen.toml`) and committed; `docs/embedding.md` is the guide.
//!
//! Three opaque handles: `PneuConfig` (plant model, gains, controller kind, by name),
//! `PneuController` and `PneuPlant` (each a model copied from the config plus its state).
//! Every entry point:
//!
//! - catches unwinds: no panic crosses the ABI (`PNEU_ERR_PANIC` instead);
//! - refuses NULL pointers (`PNEU_ERR_NULL`) without dereferencing them;
//! - returns `PNEU_OK` (0) or a negative `PNEU_ERR_*` code, the message in the thread-local
//!   `pneu_last_error()`; constructors return NULL and set `pneu_last_error_code()`.
//!
//! The step functions (`pneu_controller_step`, `pneu_plant_step`) and the checkpoint
//! functions neither allocate nor lock, on their error paths included.

#![warn(missing_docs)]

mod config;
mod controller;
mod error;
pub mod json;
mod plant;

/// The configuration, its refusals and the JSON reader as a Rust library, for crates built
/// on the C ABI's rules (the FMI units of `pneu_fmu`): not part of the C ABI.
pub mod rust {
    pub use crate::config::PneuConfig;
    pub use crate::error::{fail, last_message, Failure};
    pub use crate::json::{parse, Json};
}

pub use config::{
    pneu_config_controller, pneu_config_copy, pneu_config_free, pneu_config_get,
    pneu_config_load_gains, pneu_config_load_gains_json, pneu_config_load_params,
    pneu_config_load_params_json, pneu_config_new, pneu_config_preset, pneu_config_set, PneuConfig,
    PNEU_CONTROLLER_DSC, PNEU_CONTROLLER_LINE_PREVIEW, PNEU_CONTROLLER_NO_LINE_COMPENSATION,
};
pub use controller::{
    pneu_controller_fault, pneu_controller_free, pneu_controller_measures, pneu_controller_new,
    pneu_controller_preview_steps, pneu_controller_reset, pneu_controller_restore,
    pneu_controller_save, pneu_controller_state_size, pneu_controller_step,
    pneu_controller_step_ahead, PneuController, PNEU_CONTROLLER_STATE_BYTES,
    PNEU_FAULT_INVALID_HANDLE, PNEU_FAULT_NUMERIC, PNEU_FAULT_P_INVALID, PNEU_FAULT_P_STUCK,
    PNEU_FAULT_REF_NON_FINITE, PNEU_FAULT_REF_OUT_OF_RANGE, PNEU_FAULT_STATE_KIND,
    PNEU_FAULT_X_CONTRADICTS, PNEU_FAULT_X_NON_FINITE, PNEU_FAULT_X_OUT_OF_RANGE,
    PNEU_FAULT_X_STALE,
};
pub use error::{
    pneu_last_error, pneu_last_error_code, PNEU_ERR_ARGUMENT, PNEU_ERR_FIELD, PNEU_ERR_NON_FINITE,
    PNEU_ERR_NULL, PNEU_ERR_PANIC, PNEU_ERR_RANGE, PNEU_OK,
};
pub use plant::{pneu_plant_free, pneu_plant_new, pneu_plant_state, pneu_plant_step, PneuPlant};

#[cfg(test)]
mod tests {
    use super::*;
    use pneu_core::checkpoint::{controller_format, CONTROLLER_BYTES_MAX};
    use pneu_core::{fault, ControllerKind, DscGains, LinePreviewGains, PlantParams};

    /// The header's literals (cbindgen copies literals only) equal the core's values.
    #[test]
    fn constants_match_the_core() {
        assert_eq!(PNEU_CONTROLLER_STATE_BYTES, CONTROLLER_BYTES_MAX);
        let lens = ControllerKind::NAMES
            .iter()
            .map(|n| controller_format(ControllerKind::from_name(n).unwrap()).1);
        assert!(lens.into_iter().all(|n| n <= PNEU_CONTROLLER_STATE_BYTES));
        assert_eq!(
            [
                PNEU_FAULT_X_NON_FINITE,
                PNEU_FAULT_X_OUT_OF_RANGE,
                PNEU_FAULT_P_INVALID,
                PNEU_FAULT_REF_NON_FINITE,
                PNEU_FAULT_REF_OUT_OF_RANGE,
                PNEU_FAULT_NUMERIC,
                PNEU_FAULT_X_STALE,
                PNEU_FAULT_STATE_KIND,
                PNEU_FAULT_P_STUCK,
                PNEU_FAULT_X_CONTRADICTS,
            ],
            [
                fault::X_NON_FINITE,
                fault::X_OUT_OF_RANGE,
                fault::P_INVALID,
                fault::REF_NON_FINITE,
                fault::REF_OUT_OF_RANGE,
                fault::NUMERIC,
                fault::X_STALE,
                fault::STATE_KIND,
                fault::P_STUCK,
                fault::X_CONTRADICTS,
            ]
        );
        let all = PNEU_FAULT_X_NON_FINITE
            | PNEU_FAULT_X_OUT_OF_RANGE
            | PNEU_FAULT_P_INVALID
            | PNEU_FAULT_REF_NON_FINITE
            | PNEU_FAULT_REF_OUT_OF_RANGE
            | PNEU_FAULT_NUMERIC
            | PNEU_FAULT_X_STALE
            | PNEU_FAULT_STATE_KIND
            | PNEU_FAULT_P_STUCK
            | PNEU_FAULT_X_CONTRADICTS;
        assert_ne!(all, PNEU_FAULT_INVALID_HANDLE);
        // The codes follow the order of ControllerKind::NAMES.
        for (code, name) in ControllerKind::NAMES.iter().enumerate() {
            let kind = ControllerKind::from_name(name).unwrap();
            assert_eq!(config::kind_code(kind), code as i32);
        }
        // One namespace for config names: no plant field is also a gain field.
        for f in PlantParams::FIELDS {
            assert!(!DscGains::FIELDS.contains(f), "{f}");
            assert!(!LinePreviewGains::FIELDS.contains(f), "{f}");
            assert!(!["controller", "observer_init"].contains(f));
        }
    }
}
