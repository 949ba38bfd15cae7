//! The adaptive dynamic surface control law (paper section 3.2, docs/model.md section 5, Eq.
//! 11-26 with errata E4, E5) and the comparison law without line compensation (docs/model.md
//! section 6), one function per step of the design. Each step reads the surface errors and
//! filter states of `DscState` and writes its own; `DscLaw::step` calls them in order.
//!
//! Discretisation at the control period `T` (docs/model.md section 7): each first-order filter
//! is exact for a held input, its derivative is taken before the update, and the
//! projection (Eq. 19) is a clamp of the explicit Euler update.

use super::observer::{Observer, ObserverInput};
use super::{DscGains, DscState};
use crate::controller::frame::{LawStep, Sample};
use crate::controller::ControllerInput;
use crate::params::{coulomb_shape, PlantParams};
use crate::valve::{Valve, ValveCommand};

/// The law's immutable part: the model it believes in, the gains, the observer (the DSC
/// through the line) or none (the comparison law), and the constants derived from them for
/// the control period.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct DscLaw {
    params: PlantParams,
    valve: Valve,
    gains: DscGains,
    /// The pressure observer of Eq. 7: `Some` for the DSC through the line, `None` for the
    /// comparison law of section 6, which measures `p_a`.
    observer: Option<Observer>,
    dt: f64,
    /// `R T_s`, J/kg.
    rt: f64,
    /// Line conductance per unit valve pressure, `a(p_v)/p_v`.
    k_a: f64,
    /// Filter factors `1 - exp(-T/tau_i)` (Eq. 13, 20, 23).
    f1: f64,
    f2: f64,
    f3: f64,
    /// Filter rates `1/tau_i`.
    r1: f64,
    r2: f64,
    r3: f64,
    /// Constant load `p_b A_b + p_0 A_r`, N.
    load: f64,
    /// `1/m`.
    inv_m: f64,
    /// `1/a_bar = m / A_a` (Eq. 14: `a_bar = A_a/m`).
    inv_a_bar: f64,
    /// `V_l / (R T_s)`.
    vl_rt: f64,
    /// Robust gain `h_1^2 / (4 eta_1)` (Eq. 15).
    robust: f64,
}

/// A filter's output at this sample and its derivative (`DscLaw::filter`).
type Filtered = (f64, f64);

impl DscLaw {
    /// The law for the model `params` and the gains `gains` (both validated by the
    /// caller) at the control period `dt`, s, with the line and its observer
    /// (`through_line`) or as the comparison law.
    pub(crate) fn new(
        params: &PlantParams,
        gains: &DscGains,
        dt: f64,
        through_line: bool,
    ) -> Result<Self, crate::error::ParameterError> {
        Ok(Self {
            observer: match through_line {
                true => Some(Observer::new(params, gains.obs_injection)?),
                false => None,
            },
            valve: Valve::new(params),
            rt: params.R * params.T_s,
            k_a: params.line_conductance_coeff(),
            f1: -(-dt / gains.tau1).exp_m1(),
            f2: -(-dt / gains.tau2).exp_m1(),
            f3: -(-dt / gains.tau3).exp_m1(),
            r1: 1.0 / gains.tau1,
            r2: 1.0 / gains.tau2,
            r3: 1.0 / gains.tau3,
            load: params.p_b * params.A_b + params.p_0 * params.A_r,
            inv_m: 1.0 / params.m,
            inv_a_bar: params.m / params.A_a,
            vl_rt: params.V_l / (params.R * params.T_s),
            robust: gains.h1 * gains.h1 / (4.0 * gains.eta1),
            params: *params,
            gains: *gains,
            dt,
        })
    }

    /// The gains.
    pub(crate) fn gains(&self) -> &DscGains {
        &self.gains
    }

    /// The observer (the DSC through the line only).
    pub(crate) fn observer(&self) -> Option<&Observer> {
        self.observer.as_ref()
    }

    /// One healthy step: the observer over the last period (DSC), then the design's steps
    /// 1-5. Writes the law's state and the valve command; returns the voltage, V.
    #[inline(always)]
    fn healthy_step(
        &self,
        st: &mut DscState,
        cmd: &mut ValveCommand,
        s: &Sample,
        inp: &ControllerInput,
    ) -> f64 {
        if let (Some(observer), false) = (&self.observer, s.first) {
            // Observer over the last period (or the gap since the last valid sample,
            // during which the valve was held neutral): the chord of the sampled position
            // is its exact mean velocity, and the midpoint its mean volume; the work term
            // then telescopes, so position noise cannot drift it.
            let obs_in = ObserverInput {
                v_a: self.params.chamber_volume(0.5 * (s.x + s.x_prev)),
                v: (s.x - s.x_prev) / s.elapsed,
                p_v: 0.5 * (s.p + s.p_prev),
                a_u: s.a_u_prev,
            };
            observer.step(&mut st.observer, &obs_in, s.elapsed);
        }
        let (v, restart) = (s.v, s.restart);
        // Steps 1-2 (Eq. 11-20): virtual velocity, adaptation, virtual chamber pressure.
        let x2d = self.virtual_velocity(st, s.x_fb, inp.x_d, inp.dx_d, inp.ddx_d, restart);
        let sd = self.virtual_chamber_pressure(st, v, x2d, inp.ddx_d, restart, s.learn);
        // Steps 3-4 (Eq. 21-25): the wanted valve flow through the line, or into the one
        // volume of section 7, and the pressure the valve works against.
        let v_a = self.params.chamber_volume(s.x);
        let (q_d, p_port) = match self.observer {
            Some(_) => {
                let (p_a, p_l) = (st.observer.p_a, st.observer.p_l);
                let zd = self.virtual_line_pressure(st, p_a, s.p, v, v_a, sd, restart);
                (self.line_flow(st, p_a, p_l, s.p, zd), p_l)
            }
            None => (self.lumped_flow(st, s.p, v, v_a, sd), s.p),
        };
        // Step 5 (Eq. 26): orifice area and voltage.
        *cmd = self.valve.command(q_d, p_port);
        cmd.u
    }

    /// Step 1, virtual velocity (Eq. 11-13): `e_1 = x - x_d` and `x2bar = dx_d - k_1 e_1`
    /// (Eq. 12) through the filter `tau_1 x2d' + x2d = x2bar` (Eq. 13). `x` is the feedback
    /// position, m; `dx_d` the reference velocity, m/s, previewed by `ref_lead ddx_d`
    /// (extension; 0 is the paper's law). Sets `e1`; returns `(x2d, x2d')`, m/s and m/s^2.
    #[inline(always)]
    fn virtual_velocity(
        &self,
        st: &mut DscState,
        x: f64,
        x_d: f64,
        dx_d: f64,
        ddx_d: f64,
        first: bool,
    ) -> Filtered {
        let g = &self.gains;
        st.e1 = x - x_d;
        let x2bar = if g.ref_lead == 0.0 {
            dx_d
        } else {
            dx_d + g.ref_lead * ddx_d
        } - g.k1 * st.e1;
        filter(&mut st.x2d, x2bar, self.f1, self.r1, first)
    }

    /// Step 2, virtual chamber pressure (Eq. 14-15, 20) with the adaptation of Eq. 16-19:
    /// `s_1 = v^ - x2d`, `sbar` of Eq. 15 from the estimates before this step's update,
    /// then the estimates' update (`adapt`) and the filter `tau_2 sd' + sd = sbar` (Eq.
    /// 20). `v` is the velocity estimate, m/s; `ddx_d` the reference acceleration (only for
    /// `friction_ref`); the estimates adapt only when `learn` (the frame's plausibility
    /// gate). Sets `s1` and the estimates; returns `(sd, sd')`, Pa and Pa/s.
    #[inline(always)]
    fn virtual_chamber_pressure(
        &self,
        st: &mut DscState,
        v: f64,
        (x2d, dx2d): Filtered,
        ddx_d: f64,
        first: bool,
        learn: bool,
    ) -> Filtered {
        let g = &self.gains;
        st.s1 = v - x2d;
        // Friction compensation: the paper's S_f(v^), or (extension) S_f of the filtered
        // virtual velocity x_2d with a preview, which reverses with the reference instead
        // of after the piston. The adaptation (Eq. 17) keeps the paper's regressor S_f(v^):
        // the friction acts through the true velocity, and a regressor that leads it lets
        // F^ drift to its bound on plants with little friction.
        let s_f_v = coulomb_shape(v);
        let s_f = if g.friction_ref == 0.0 {
            s_f_v
        } else {
            coulomb_shape(
                (1.0 - g.friction_ref) * v + g.friction_ref * (x2d + g.friction_lead * ddx_d),
            )
        };
        let sbar = ((self.load + st.b_hat * v + st.F_f_hat * s_f + st.d_f_hat) * self.inv_m + dx2d
            - (g.k2 + self.robust) * st.s1)
            * self.inv_a_bar;
        if learn {
            self.adapt(st, v, s_f_v);
        }
        filter(&mut st.sd, sbar, self.f2, self.r2, first)
    }

    /// Adaptation with projection (Eq. 16-19): `b^' = -(gamma_1/m) v^ s_1`,
    /// `F^' = -(gamma_2/m) S_f(v^) s_1`, `d^' = -(gamma_3/m) s_1`, one explicit Euler step
    /// each, clamped to the estimate's bounds (the discrete projection of Eq. 19). `s_f_v`
    /// is the regressor `S_f(v^)`.
    #[inline(always)]
    fn adapt(&self, st: &mut DscState, v: f64, s_f_v: f64) {
        let (g, dt) = (&self.gains, self.dt);
        let rate = -st.s1 * self.inv_m;
        st.b_hat = (st.b_hat + dt * g.gamma1 * v * rate).clamp(g.b_min, g.b_max);
        st.F_f_hat = (st.F_f_hat + dt * g.gamma2 * s_f_v * rate).clamp(g.F_f_min, g.F_f_max);
        st.d_f_hat = (st.d_f_hat + dt * g.gamma3 * rate).clamp(g.d_f_min, g.d_f_max);
    }

    /// Step 3, virtual line pressure (Eq. 21-23, E4): `s_2 = p^_a - sd` and
    /// `zbar = (V_a/RTa) [(RTa/V_a + A_a v^/V_a) p^_a + sd' - k_3 s_2]` (Eq. 22 with the sign
    /// of E4, `RTa = R T_s a(p_v)`) through the filter `tau_3 zd' + zd = zbar` (Eq. 23).
    /// `p_a` is the observer's `p^_a`, Pa; `p_v` the measured valve-port pressure, Pa;
    /// `v_a` the chamber volume, m^3. Sets `s2`; returns `(zd, zd')`, Pa and Pa/s.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn virtual_line_pressure(
        &self,
        st: &mut DscState,
        p_a: f64,
        p_v: f64,
        v: f64,
        v_a: f64,
        (sd, dsd): Filtered,
        first: bool,
    ) -> Filtered {
        let rta = self.rt * self.k_a * p_v;
        st.s2 = p_a - sd;
        // z_bar = (V_a/rta) ((rta/V_a + A_a v/V_a) p_a + ds_d - k3 s2), one division.
        let zbar = ((rta + self.params.A_a * v) * p_a + v_a * (dsd - self.gains.k3 * st.s2)) / rta;
        filter(&mut st.zd, zbar, self.f3, self.r3, first)
    }

    /// Step 4, wanted valve mass flow (Eq. 24-25, E5): `s_3 = p^_l - zd` and
    /// `q_d = a(p_v) (p^_l - p^_a) + (V_l/(R T_s)) (zd' - k_4 s_3)` (Eq. 25 with the factor
    /// of E5). Pressures in Pa; sets `s3`; returns `q_d`, kg/s.
    #[inline(always)]
    fn line_flow(
        &self,
        st: &mut DscState,
        p_a: f64,
        p_l: f64,
        p_v: f64,
        (zd, dzd): Filtered,
    ) -> f64 {
        st.s3 = p_l - zd;
        let a = self.k_a * p_v;
        a * (p_l - p_a) + self.vl_rt * (dzd - self.gains.k4 * st.s3)
    }

    /// Steps 3-4 of the comparison law without line compensation (docs/model.md section 6,
    /// paper Fig. 4): one volume `V = V_a + V_l` at the measured chamber pressure `p_a`,
    /// Pa: `s_2 = p_a - sd`, `q_d = (V/(R T_s)) [sd' - k_3 s_2 + (A_a v^/V) p_a]`. Sets `s2`
    /// and `s3 = 0`; returns `q_d`, kg/s.
    #[inline(always)]
    fn lumped_flow(
        &self,
        st: &mut DscState,
        p_a: f64,
        v: f64,
        v_a: f64,
        (sd, dsd): Filtered,
    ) -> f64 {
        let p = &self.params;
        let vol = v_a + p.V_l;
        st.s2 = p_a - sd;
        st.s3 = 0.0;
        vol / self.rt * (dsd - self.gains.k3 * st.s2 + p.A_a * v / vol * p_a)
    }
}

impl LawStep for DscLaw {
    type State = DscState;

    #[inline(always)]
    fn step(
        &self,
        st: &mut DscState,
        cmd: &mut ValveCommand,
        s: &Sample,
        inp: &ControllerInput,
    ) -> f64 {
        self.healthy_step(st, cmd, s, inp)
    }

    #[inline(always)]
    fn finite(st: &DscState) -> bool {
        st.finite()
    }

    fn guard(st: &mut DscState, action: crate::controller::frame::Guard) {
        st.guard(action);
    }

    // The DSC steps a local copy (`IN_PLACE` false): it saves no plain part.
    type Plain = ();
    fn save_plain(_: &DscState) {}
    fn restore_plain(_: &mut DscState, _: &()) {}
    fn finite_plain(st: &DscState) -> bool {
        st.finite()
    }
}

/// One step of the first-order filter `tau y' + y = ybar` discretised exactly for a held
/// input (the DSC filters, Eq. 13, 20, 23; docs/model.md section 7): returns the output at this
/// sample and its derivative `(ybar - y)/tau` (`rate = 1/tau`, `factor = 1 - exp(-T/tau)`),
/// both before the update; `first` sets `y(0) = ybar(0)`.
#[inline(always)]
fn filter(y: &mut f64, ybar: f64, factor: f64, rate: f64, first: bool) -> Filtered {
    if first {
        *y = ybar;
    }
    let out = *y;
    let slope = (ybar - out) * rate;
    *y += factor * (ybar - out);
    (out, slope)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filter_is_exact_for_constant_input() {
        let tau = 0.004;
        let factor = -(-1e-3f64 / tau).exp_m1();
        // Starts on its input and stays there with zero slope.
        let mut y = 0.0;
        let (out, slope) = filter(&mut y, 3.5, factor, 1.0 / tau, true);
        assert_eq!((out, slope, y), (3.5, 0.0, 3.5));
        for _ in 0..100 {
            let (out, slope) = filter(&mut y, 3.5, factor, 1.0 / tau, false);
            assert_eq!((out, slope), (3.5, 0.0));
        }
        // A step of the input: the samples follow 1 - exp(-t/tau) exactly.
        for k in 1..=20 {
            filter(&mut y, 4.5, factor, 1.0 / tau, false);
            let exact = 4.5 - (-(k as f64) * 1e-3 / tau).exp();
            assert!((y - exact).abs() < 1e-14, "k {k}: {y} vs {exact}");
        }
    }
}
