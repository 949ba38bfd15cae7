//! The line-preview law's mutable state.

use super::LinePreviewGains;
use crate::checkpoint::Slot;
use crate::controller::frame::{Guard, Trusted};

/// Words of the estimator's trusted state: the estimates, the information matrix and
/// vector.
pub const TRUSTED_WORDS: usize = 12;

/// Capacity of the estimator's delay line, samples: `est_delay / dt` may not exceed it.
pub const LINE_HISTORY: usize = 64;

/// The mutable part of the line-preview law: its estimates, the estimator's delay line,
/// covariance and filters, and the feedforward's memory. Plain data.
#[allow(non_snake_case)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinePreviewState {
    /// Estimate of the viscous friction `b`, N s/m.
    pub b_hat: f64,
    /// Estimate of the Coulomb friction `F_f`, N.
    pub F_f_hat: f64,
    /// Estimate of the load `d_f`, N.
    pub d_f_hat: f64,
    /// The chamber pressure reconstructed from the measured `p_v` (part 3): an estimate of
    /// `p_a` `est_delay` ago, not of the present `p_a`, Pa.
    pub p_a_rec: f64,
    /// Position error `x - x_d` of the last step, m.
    pub e: f64,
    /// Velocity estimates of the last `LINE_HISTORY` steps (ring buffer), m/s.
    pub history: [f64; LINE_HISTORY],
    /// Index of the oldest sample in `history`.
    pub head: usize,
    /// The estimator's information matrix (the inverse of its covariance), upper triangle
    /// `(bb, bF, bd, FF, Fd, dd)`.
    pub info: [f64; 6],
    /// The estimator's information vector: `info * [b, F_f, d_f]` of its least-squares
    /// solution.
    pub info_vec: [f64; 3],
    /// The prior `[b, F_f, d_f]` the estimates start from and are regularized toward.
    pub prior: [f64; 3],
    /// First stage of the estimator's low-pass: force, velocity, friction shape.
    pub lp1: [f64; 3],
    /// Second stage (the filtered signals).
    pub lp2: [f64; 3],
    /// Integral part of the position feedback, N.
    pub force_i: f64,
    /// Reference acceleration of the last step (for the jerk), m/s^2.
    pub a_prev: f64,
    /// Wanted chamber pressure `p*` of the last step, Pa.
    pub p_star: f64,
    /// Valve-end source pressure `P` of the last step, Pa.
    pub p_src: f64,
    /// Feedback force of the last step (proportional, derivative and integral), N.
    pub f_fb: f64,
    /// The valve loop's low-passed `p_v` (`pv_filter`), Pa.
    pub p_v_filtered: f64,
    /// The estimator's trusted state `[b^, F^_f, d^_f, info, info_vec]` (restored after
    /// a fault).
    pub trust: Trusted<TRUSTED_WORDS>,
}

/// The scalar fields a plain step writes, in [`PlainStep::scalars`]'s order: one list for
/// saving them (an array expression) and restoring them (an assignee).
macro_rules! plain_scalars {
    ($s:expr) => {
        [
            $s.b_hat,
            $s.F_f_hat,
            $s.d_f_hat,
            $s.p_a_rec,
            $s.e,
            $s.force_i,
            $s.a_prev,
            $s.p_star,
            $s.p_src,
            $s.f_fb,
            $s.p_v_filtered,
        ]
    };
}

impl LinePreviewState {
    /// Words of the state in a checkpoint: `LEGACY_WORDS`, then `EXT_WORDS`.
    pub const WORDS: usize = Self::LEGACY_WORDS + Self::EXT_WORDS;
    /// Words in the formats before the trusted estimates (`PNEULP01/02`).
    pub const LEGACY_WORDS: usize = LINE_HISTORY + 30;
    /// Words of the trusted estimates, written after the frame's.
    pub const EXT_WORDS: usize = 2 * TRUSTED_WORDS;

    /// The state before the first step (the estimates are set from the model and the
    /// measured pressure at the first valid step).
    pub fn new(gains: &LinePreviewGains) -> Self {
        Self {
            b_hat: 0.0,
            F_f_hat: 0.0,
            d_f_hat: 0.0,
            p_a_rec: 0.0,
            e: 0.0,
            history: [0.0; LINE_HISTORY],
            head: 0,
            info: prior_info(gains),
            info_vec: [0.0; 3],
            prior: [0.0; 3],
            lp1: [0.0; 3],
            lp2: [0.0; 3],
            force_i: 0.0,
            a_prev: 0.0,
            p_star: 0.0,
            p_src: 0.0,
            f_fb: 0.0,
            p_v_filtered: 0.0,
            trust: Trusted::new([0.0; TRUSTED_WORDS]),
        }
    }

    /// The trusted estimates' fields, in checkpoint order (after the frame's).
    pub(crate) fn ext_slots(&mut self) -> [(&'static str, Slot<'_>); 2] {
        [
            ("trusted", Slot::Array(&mut self.trust.trusted)),
            ("candidate", Slot::Array(&mut self.trust.candidate)),
        ]
    }

    /// Applies `action` to the estimator's trusted state.
    pub(crate) fn guard(&mut self, action: Guard) {
        let i = &self.info;
        let v = &self.info_vec;
        let now = [
            self.b_hat,
            self.F_f_hat,
            self.d_f_hat,
            i[0],
            i[1],
            i[2],
            i[3],
            i[4],
            i[5],
            v[0],
            v[1],
            v[2],
        ];
        let [b, f, d, i0, i1, i2, i3, i4, i5, v0, v1, v2] = self.trust.apply(action, now);
        (self.b_hat, self.F_f_hat, self.d_f_hat) = (b, f, d);
        self.info = [i0, i1, i2, i3, i4, i5];
        self.info_vec = [v0, v1, v2];
    }

    /// The one list of the state's fields, by name, in checkpoint order.
    pub(crate) fn slots(&mut self) -> [(&'static str, Slot<'_>); 18] {
        [
            ("b_hat", Slot::F64(&mut self.b_hat)),
            ("F_f_hat", Slot::F64(&mut self.F_f_hat)),
            ("d_f_hat", Slot::F64(&mut self.d_f_hat)),
            ("p_a_rec", Slot::F64(&mut self.p_a_rec)),
            ("e", Slot::F64(&mut self.e)),
            ("history", Slot::Array(&mut self.history)),
            ("head", Slot::Index(&mut self.head, LINE_HISTORY)),
            ("info", Slot::Array(&mut self.info)),
            ("info_vec", Slot::Array(&mut self.info_vec)),
            ("prior", Slot::Array(&mut self.prior)),
            ("lp1", Slot::Array(&mut self.lp1)),
            ("lp2", Slot::Array(&mut self.lp2)),
            ("force_i", Slot::F64(&mut self.force_i)),
            ("a_prev", Slot::F64(&mut self.a_prev)),
            ("p_star", Slot::F64(&mut self.p_star)),
            ("p_src", Slot::F64(&mut self.p_src)),
            ("f_fb", Slot::F64(&mut self.f_fb)),
            ("p_v_filtered", Slot::F64(&mut self.p_v_filtered)),
        ]
    }

    /// Whether the values a step carries over (estimates, covariance, filters, integral,
    /// pressures) are finite; the delay line holds velocity estimates, checked where they
    /// are made.
    #[inline(always)]
    pub(crate) fn finite(&self) -> bool {
        self.finite_plain() && self.trust.finite()
    }

    /// [`LinePreviewState::finite`] without the trusted estimates, which only a guard
    /// action writes.
    #[inline(always)]
    pub(crate) fn finite_plain(&self) -> bool {
        self.info
            .iter()
            .chain(&self.info_vec)
            .chain(&self.lp1)
            .chain(&self.lp2)
            .all(|v| v.is_finite())
            && [self.b_hat, self.F_f_hat, self.d_f_hat, self.p_a_rec]
                .iter()
                .all(|v| v.is_finite())
            && (self.force_i
                + self.a_prev
                + self.p_star
                + self.p_src
                + self.f_fb
                + self.p_v_filtered)
                .is_finite()
    }

    /// The words a plain step writes (it neither starts, restarts nor applies a guard
    /// action): every field but the prior, the trusted estimates and the delay line, of
    /// which it writes one sample (at `head`) and moves `head`.
    #[inline(always)]
    pub(crate) fn save_plain(&self) -> PlainStep {
        PlainStep {
            scalars: plain_scalars!(self),
            info: self.info,
            info_vec: self.info_vec,
            lp1: self.lp1,
            lp2: self.lp2,
            head: self.head,
            sample: self.history.get(self.head).copied().unwrap_or(0.0),
        }
    }

    /// Puts back what [`LinePreviewState::save_plain`] saved.
    #[inline(always)]
    pub(crate) fn restore_plain(&mut self, saved: &PlainStep) {
        plain_scalars!(self) = saved.scalars;
        (self.info, self.info_vec, self.lp1, self.lp2) =
            (saved.info, saved.info_vec, saved.lp1, saved.lp2);
        self.head = saved.head;
        if let Some(slot) = self.history.get_mut(saved.head) {
            *slot = saved.sample;
        }
    }
}

/// What a plain line-preview step writes, saved before it (see
/// [`LinePreviewState::save_plain`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlainStep {
    scalars: [f64; 11],
    info: [f64; 6],
    info_vec: [f64; 3],
    lp1: [f64; 3],
    lp2: [f64; 3],
    head: usize,
    sample: f64,
}

/// The prior's information: the inverse of the start covariance `diag(b_spread^2,
/// F_f_spread^2, d_f_spread^2)` (upper triangle).
pub(super) fn prior_info(g: &LinePreviewGains) -> [f64; 6] {
    [
        1.0 / (g.b_spread * g.b_spread),
        0.0,
        0.0,
        1.0 / (g.F_f_spread * g.F_f_spread),
        0.0,
        1.0 / (g.d_f_spread * g.d_f_spread),
    ]
}
