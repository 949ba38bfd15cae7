//! The line-preview controller (`ControllerKind::LinePreview`; an extension, not in the
//! paper; docs/controllers.md): a controller built for a line with waves rather than the
//! lumped line of the paper's design. Three parts:
//!
//! 1. **Previewed feedforward through the line.** The reference is extrapolated by the
//!    preview `preview` (about the line's delay) from its position, velocity,
//!    acceleration and the jerk of the sampled acceleration. The force balance of Eq. 1 at
//!    the previewed reference gives the chamber pressure `p*` the reference needs (with the
//!    estimates of `b`, `F_f` and the load), the flow into the chamber that makes it, and the
//!    valve-end source pressure `P = p* + preview_lag dp*/dt + flow_ff (Z_c + 1/a)
//!    Q_a*`: for a valve that is a source matched to the line (below), `p_a(t) = P(t - tau) -
//!    Z_c Q_a(t)` on a lossless line, so the preview cancels the delay `tau` and the flow
//!    term the drop the moving piston causes; the rate term inverts a lag (on the lumped
//!    line, whose matched response is a first-order lag of `Z_c V_l/(R T_s)`, about 40 ms).
//! 2. **A valve matched to the line.** The wanted valve flow is `(P - p_v) impedance /
//!    Z_c` with the measured `p_v` and the line's characteristic impedance (mass-flow form)
//!    `Z_c = c / A_l`: a source of internal impedance `Z_c` absorbs the waves the chamber
//!    reflects, which damps the line's resonances instead of ringing them. The flow is
//!    inverted through the valve model (Eq. 5, 26) at the measured `p_v`.
//! 3. **Position feedback and an estimator that sees through the line.** A PID in force
//!    units (`kp`, `kd`, `ki`) adds to `P`; its integrator starts from the load the
//!    pressure at rest shows. The friction and load estimates come from a recursive least
//!    squares fit of Eq. 1 in the line's delayed frame: the wave leaving the line at the valve,
//!    `g = (p_v - Z_c q_v)/2` with the valve flow `q_v` of the last command, is the wave the
//!    chamber reflected `tau` earlier, so `p_v - Z_c (q_v - Q_a(t - tau))` reconstructs
//!    `p_a(t - tau)` (on the lumped line, where `Z_c C_l` is about the same 40 ms, it is
//!    `p_a` delayed to first order). The force it gives is regressed on the velocity
//!    `est_delay` ago, both through the same second-order low-pass `est_bandwidth`
//!    (which also supplies the inertia term without differentiating twice), with
//!    exponential forgetting `est_memory` only while the piston moves faster than
//!    `est_v_min` (excitation-aware: no drift at rest), the covariance bounded by its
//!    start `diag(b_spread^2, F_f_spread^2, d_f_spread^2)` and the estimates projected
//!    onto `[b_min, b_max]` etc.
//!
//! The estimates start from the controller's model (`PlantParams::b`, `F_f`; the load from
//! the measured `p_v` at the first step, the piston taken at rest), not from the DSC's
//! a-priori `b_hat0`, `F_f_hat0`: through the line's delay a friction error at the first
//! motion costs centimetres, so this controller needs the plant's friction to about a
//! newton (identified from a log: `pneumri.identify`) and refines it online.
//!
//! Files: `law` (the law's model and its step: parts 1-2 and the feedback), `estimator`
//! (part 3's estimator), `state` (the law's mutable state), `gains` (`LinePreviewGains`).

mod estimator;
pub mod gains;
mod law;
mod state;

pub use self::gains::{model_feedback, LinePreviewGains};
pub(crate) use self::law::LinePreviewLaw;
pub use self::state::{LinePreviewState, LINE_HISTORY};
