//! The controller step and the plant step never touch the heap: a counting global
//! allocator sees zero allocations over thousands of closed-loop steps.
#![allow(clippy::unwrap_used)]

use pneu_core::*;
mod common;
use common::allocations as count;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

#[test]
fn controller_and_plant_steps_do_not_allocate() {
    for kind in [
        ControllerKind::Dsc,
        ControllerKind::NoLineCompensation,
        ControllerKind::LinePreview,
    ] {
        let params = PlantParams::default();
        let plant = LumpedPlant::new(params, Integrator::default()).unwrap();
        let ctrl = Controller::new(params, Gains::default_for(kind), kind, 1e-3).unwrap();
        let mut cs = ctrl.initial_state(2.0e5).unwrap();
        let reference = Reference::sine();
        let mut ps = plant.rest_state(reference.at(0, 1e-3).x).unwrap();
        let before = count();
        let mut faults = 0;
        for k in 0..5000 {
            let r = reference.at(k, 1e-3);
            let m = plant.measure(&mut ps);
            // Every 1000th sample is garbage: the fault path must not allocate either.
            let x = if k % 1000 == 999 { f64::NAN } else { m.x };
            let input = ControllerInput {
                x,
                p_v: m.p_v,
                p_a: ps.p_a,
                x_d: r.x,
                dx_d: r.dx,
                ddx_d: r.ddx,
            };
            let u = ctrl.step(&mut cs, &input);
            faults += (cs.fault() != 0) as usize;
            plant.step(&mut ps, u, 1e-3).unwrap();
        }
        let after = count();
        assert_eq!(faults, 5);
        assert_eq!(
            after - before,
            0,
            "{kind:?}: {} allocations in 5000 steps",
            after - before
        );
        // The counter works: a Vec allocates.
        let v: Vec<f64> = Vec::with_capacity(8);
        assert!(count() > after);
        drop(v);
    }
}
