//! The paper's adaptive dynamic surface controller with the pressure observer
//! (docs/model.md sections 4-5, Eq. 7, 11-26 with errata E4, E5), and the comparison law
//! without line compensation (section 6, paper Fig. 4) that shares its steps 1-2: the law
//! (`law`), its gains (`gains`), the observer (`observer`) and the law's state (`DscState`).

pub mod gains;
mod law;
pub mod observer;

pub use self::gains::{DscGains, PRESETS};
pub(crate) use self::law::DscLaw;
use self::observer::ObserverState;
use crate::checkpoint::Slot;
use crate::controller::frame::{Guard, Trusted};

/// The DSC law's mutable state: the observer's estimates, the DSC filters, the adaptive
/// estimates and the surface errors of the last step. Plain data.
#[allow(non_snake_case)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DscState {
    /// Observer estimates `p^_a`, `p^_l` (Eq. 7), Pa. The comparison law has no observer:
    /// its estimates stay at their start.
    pub observer: ObserverState,
    /// Filtered virtual velocity `x_2d` (Eq. 13), m/s.
    pub x2d: f64,
    /// Filtered virtual chamber pressure `zeta_d` (Eq. 20), Pa.
    pub sd: f64,
    /// Filtered virtual line pressure (Eq. 23), Pa.
    pub zd: f64,
    /// Estimate `b^` (Eq. 16), N s/m.
    pub b_hat: f64,
    /// Estimate `F^_f` (Eq. 17), N.
    pub F_f_hat: f64,
    /// Estimate `d^_f` (Eq. 18), N.
    pub d_f_hat: f64,
    /// Surface errors of the last step: `e_1 = x - x_d` (Eq. 11), `s_1`, `s_2`, `s_3`.
    pub e1: f64,
    /// See `e1`.
    pub s1: f64,
    /// See `e1`.
    pub s2: f64,
    /// See `e1`.
    pub s3: f64,
    /// The trusted estimates `[b^, F^_f, d^_f]` (restored after a fault).
    pub trust: Trusted<3>,
}

impl DscState {
    /// Words of the state in a checkpoint: `LEGACY_WORDS`, then `EXT_WORDS`.
    pub const WORDS: usize = Self::LEGACY_WORDS + Self::EXT_WORDS;
    /// Words in the formats before the trusted estimates (`PNEUCS03/05`).
    pub const LEGACY_WORDS: usize = 12;
    /// Words of the trusted estimates, written after the frame's.
    pub const EXT_WORDS: usize = 6;

    /// The state before the first step: the a-priori estimates of `gains`, the observer
    /// at `observer_init` Pa (both pressures).
    pub fn new(gains: &DscGains, observer_init: f64) -> Self {
        Self {
            observer: ObserverState {
                p_a: observer_init,
                p_l: observer_init,
            },
            x2d: 0.0,
            sd: 0.0,
            zd: 0.0,
            b_hat: gains.b_hat0,
            F_f_hat: gains.F_f_hat0,
            d_f_hat: gains.d_f_hat0,
            e1: 0.0,
            s1: 0.0,
            s2: 0.0,
            s3: 0.0,
            trust: Trusted::new([gains.b_hat0, gains.F_f_hat0, gains.d_f_hat0]),
        }
    }

    /// The one list of the state's fields, by name, in checkpoint order (format 03's).
    pub(crate) fn slots(&mut self) -> [(&'static str, Slot<'_>); Self::LEGACY_WORDS] {
        [
            ("p_a_hat", Slot::Pressure(&mut self.observer.p_a)),
            ("p_l_hat", Slot::Pressure(&mut self.observer.p_l)),
            ("x2d", Slot::F64(&mut self.x2d)),
            ("sd", Slot::F64(&mut self.sd)),
            ("zd", Slot::F64(&mut self.zd)),
            ("b_hat", Slot::F64(&mut self.b_hat)),
            ("F_f_hat", Slot::F64(&mut self.F_f_hat)),
            ("d_f_hat", Slot::F64(&mut self.d_f_hat)),
            ("e1", Slot::F64(&mut self.e1)),
            ("s1", Slot::F64(&mut self.s1)),
            ("s2", Slot::F64(&mut self.s2)),
            ("s3", Slot::F64(&mut self.s3)),
        ]
    }

    /// The trusted estimates' fields, in checkpoint order (after the frame's).
    pub(crate) fn ext_slots(&mut self) -> [(&'static str, Slot<'_>); 2] {
        [
            ("trusted", Slot::Array(&mut self.trust.trusted)),
            ("candidate", Slot::Array(&mut self.trust.candidate)),
        ]
    }

    /// Applies `action` to the trusted estimates.
    pub(crate) fn guard(&mut self, action: Guard) {
        let now = [self.b_hat, self.F_f_hat, self.d_f_hat];
        [self.b_hat, self.F_f_hat, self.d_f_hat] = self.trust.apply(action, now);
    }

    /// Whether the values a step carries over are finite.
    #[inline(always)]
    pub(crate) fn finite(&self) -> bool {
        [
            self.observer.p_a,
            self.observer.p_l,
            self.x2d,
            self.sd,
            self.zd,
            self.b_hat,
            self.F_f_hat,
            self.d_f_hat,
        ]
        .iter()
        .all(|v| v.is_finite())
            && self.trust.finite()
    }
}
