//! Adaptive dynamic surface controller with the pressure observer (MODEL.md sections 5-6,
//! Eq. 7, 11-26 with errata E4, E5) and the comparison controller without line
//! compensation (section 7, paper Fig. 4).

use crate::error::ParameterError;
use crate::gains::DscGains;
use crate::observer::{observer_step, ObserverInput, ObserverState};
use crate::params::{coulomb_shape, PlantParams};
use crate::valve::{Valve, U_NEUTRAL};

/// Which control law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// The paper's proposed controller: observer + 4-step DSC through the line (section 6).
    Dsc,
    /// The same algorithm with the line counted as dead volume of chamber A and `p_a`
    /// measured (section 7).
    NoLineCompensation,
}

impl ControllerKind {
    /// Names as the Python API and the CLI spell them.
    pub const NAMES: &'static [&'static str] = &["dsc", "no-line-compensation"];

    /// Parses a name of `NAMES`.
    pub fn from_name(name: &str) -> Result<Self, ParameterError> {
        match name {
            "dsc" => Ok(Self::Dsc),
            "no-line-compensation" => Ok(Self::NoLineCompensation),
            _ => Err(ParameterError::other(
                "controller",
                name,
                format!("one of {}", Self::NAMES.join(", ")),
            )),
        }
    }

    /// The name of this kind.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Dsc => "dsc",
            Self::NoLineCompensation => "no-line-compensation",
        }
    }
}

/// One sample of the controller's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerInput {
    /// Measured piston position, m.
    pub x: f64,
    /// Measured pressure, Pa: the valve-port pressure `p_v` for `Dsc`, the chamber
    /// pressure `p_a` for `NoLineCompensation`.
    pub p: f64,
    /// Reference position `x_d`, m.
    pub x_d: f64,
    /// Reference velocity `dx_d/dt`, m/s.
    pub dx_d: f64,
    /// Reference acceleration, m/s^2. The paper's law does not use it (DSC needs no
    /// derivatives of the reference beyond `dx_d`); only the `friction_lead` extension does.
    pub ddx_d: f64,
}

/// Fault flags of the last step (bit set). A faulty step commands the neutral valve and
/// leaves every internal state untouched.
pub mod fault {
    /// The position measurement was not finite.
    pub const X_NON_FINITE: u32 = 1;
    /// The position measurement was outside the stroke (with a 5 mm margin).
    pub const X_OUT_OF_RANGE: u32 = 2;
    /// The pressure measurement was not finite or not in [0.1 p_0, 2 p_s].
    pub const P_INVALID: u32 = 4;
    /// The reference was not finite.
    pub const REF_NON_FINITE: u32 = 8;
    /// The reference was outside the stroke (5 mm margin) or faster than 10 m/s or
    /// 10^4 m/s^2.
    pub const REF_OUT_OF_RANGE: u32 = 16;
    /// The step produced a non-finite command or estimate (the step is undone).
    pub const NUMERIC: u32 = 32;
    /// The position reading has not changed for `DscGains::stale_time` while the
    /// reference moves faster than `STALE_SPEED` and the piston is off the end stops: the
    /// sensor is taken as frozen.
    pub const X_STALE: u32 = 64;
    /// Reference speed above which an unchanging position reading counts as stale, m/s.
    pub const STALE_SPEED: f64 = 0.005;
}

#[allow(non_snake_case)]
/// Mutable state of the controller: velocity estimator, observer, DSC filters, adaptive
/// estimates and the last command. Plain data, updated in place by `Controller::step`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerState {
    /// Control steps taken (including faulty ones).
    pub steps: u64,
    /// Whether the filters have been initialised (`y(0) = ybar(0)`).
    pub started: bool,
    /// Last valid position sample, m.
    pub x_prev: f64,
    /// Last valid pressure sample, Pa.
    pub p_prev: f64,
    /// Velocity estimator: filtered position, m.
    pub x_hat: f64,
    /// Position notch (extension `notch_freq`): last two inputs and outputs, m.
    pub notch: [f64; 4],
    /// Velocity estimator: velocity estimate `v^`, m/s.
    pub v_hat: f64,
    /// Observer estimates `p^_a`, `p^_l` (Eq. 7), Pa.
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
    /// Surface errors of the last step: `e_1`, `s_1`, `s_2`, `s_3`.
    pub e1: f64,
    /// See `e1`.
    pub s1: f64,
    /// See `e1`.
    pub s2: f64,
    /// See `e1`.
    pub s3: f64,
    /// Wanted valve mass flow `q_d` of the last step (Eq. 25), kg/s.
    pub q_d: f64,
    /// Commanded valve area after saturation, m^2.
    pub a_u: f64,
    /// Commanded valve voltage, V.
    pub u: f64,
    /// Whether the last command hit the valve's limit.
    pub saturated: bool,
    /// Fault flags of the last step (see `fault`), 0 when healthy.
    pub fault: u32,
    /// Faulty steps since the start.
    pub fault_count: u64,
    /// Control periods since the last valid sample (0 while healthy).
    pub gap: u64,
    /// Consecutive samples with an unchanged position reading while the reference moved.
    pub stale: u64,
}

/// The controller's immutable part: model parameters it believes in, gains, control
/// period and kind. All mutable data lives in `ControllerState`.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    params: PlantParams,
    valve: Valve,
    gains: DscGains,
    kind: ControllerKind,
    dt: f64,
    rt: f64,
    k_a: f64,
    /// Filter factors `1 - exp(-T/tau_i)`.
    f1: f64,
    f2: f64,
    f3: f64,
    /// Filter rates `1/tau_i`.
    r1: f64,
    r2: f64,
    r3: f64,
    /// Velocity estimator gains (alpha-beta filter); `beta_dt = beta/T`.
    alpha: f64,
    beta_dt: f64,
    /// Constant load `p_b A_b + p_0 A_r`, N.
    load: f64,
    /// Samples of an unchanged reading that make it stale (0: detection off).
    stale_limit: u64,
    /// `1/m`.
    inv_m: f64,
    /// `1/a_bar = m / A_a` (Eq. 14: `a_bar = A_a/m`).
    inv_a_bar: f64,
    /// `V_l / (R T_s)`.
    vl_rt: f64,
    /// Notch coefficients `(b0, b1, a2)` (`b2 = b0`, `a1 = b1`), when on.
    notch: Option<(f64, f64, f64)>,
    /// Robust gain `h_1^2 / (4 eta_1)` (Eq. 15).
    robust: f64,
}

impl Controller {
    /// Builds a controller. `params` is the model the controller believes in; its true
    /// friction and disturbance fields (`b`, `F_f`, `d_f`) are NOT used (the controller
    /// adapts its own estimates from `gains`). `dt` is the control period, s.
    pub fn new(
        params: PlantParams,
        gains: DscGains,
        kind: ControllerKind,
        dt: f64,
    ) -> Result<Self, ParameterError> {
        params.validate()?;
        gains.validate()?;
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.01) {
            return Err(ParameterError::new(
                "dt",
                dt,
                "a control period in (0, 0.01] s",
            ));
        }
        if gains.notch_freq * dt >= 0.45 {
            return Err(ParameterError::new(
                "notch_freq",
                gains.notch_freq,
                format!("a notch below 0.45/dt = {} Hz for dt = {dt} s", 0.45 / dt),
            ));
        }
        let rho = (-gains.omega_v * dt).exp();
        Ok(Self {
            valve: Valve::new(&params),
            rt: params.R * params.T_s,
            k_a: params.line_conductance_coeff(),
            f1: -(-dt / gains.tau1).exp_m1(),
            f2: -(-dt / gains.tau2).exp_m1(),
            f3: -(-dt / gains.tau3).exp_m1(),
            r1: 1.0 / gains.tau1,
            r2: 1.0 / gains.tau2,
            r3: 1.0 / gains.tau3,
            alpha: 1.0 - rho * rho,
            beta_dt: (1.0 - rho) * (1.0 - rho) / dt,
            load: params.p_b * params.A_b + params.p_0 * params.A_r,
            stale_limit: (gains.stale_time / dt).round() as u64,
            inv_m: 1.0 / params.m,
            inv_a_bar: params.m / params.A_a,
            vl_rt: params.V_l / (params.R * params.T_s),
            notch: notch_coefficients(gains.notch_freq, gains.notch_q, dt),
            robust: gains.h1 * gains.h1 / (4.0 * gains.eta1),
            params,
            gains,
            kind,
            dt,
        })
    }

    /// The model parameters.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The gains.
    pub fn gains(&self) -> &DscGains {
        &self.gains
    }

    /// The control law.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// The control period, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// A fresh state: a-priori estimates, observer at `observer_init` Pa (both pressures),
    /// valve neutral. The filters start on the first valid step.
    pub fn initial_state(&self, observer_init: f64) -> Result<ControllerState, ParameterError> {
        if !(observer_init.is_finite() && observer_init > 0.0) {
            return Err(ParameterError::new(
                "observer_init",
                observer_init,
                "a finite pressure > 0 Pa",
            ));
        }
        Ok(ControllerState {
            steps: 0,
            started: false,
            x_prev: 0.0,
            p_prev: 0.0,
            x_hat: 0.0,
            notch: [0.0; 4],
            v_hat: 0.0,
            observer: ObserverState {
                p_a: observer_init,
                p_l: observer_init,
            },
            x2d: 0.0,
            sd: 0.0,
            zd: 0.0,
            b_hat: self.gains.b_hat0,
            F_f_hat: self.gains.F_f_hat0,
            d_f_hat: self.gains.d_f_hat0,
            e1: 0.0,
            s1: 0.0,
            s2: 0.0,
            s3: 0.0,
            q_d: 0.0,
            a_u: 0.0,
            u: U_NEUTRAL,
            saturated: false,
            fault: 0,
            fault_count: 0,
            gap: 0,
            stale: 0,
        })
    }

    /// Classifies an input sample; 0 when it can be used.
    fn input_faults(&self, inp: &ControllerInput) -> u32 {
        let half = 0.5 * self.params.L_c;
        let mut f = 0;
        if !inp.x.is_finite() {
            f |= fault::X_NON_FINITE;
        } else if inp.x.abs() > half + 0.005 {
            f |= fault::X_OUT_OF_RANGE;
        }
        if !(inp.p.is_finite() && inp.p >= 0.1 * self.params.p_0 && inp.p <= 2.0 * self.params.p_s)
        {
            f |= fault::P_INVALID;
        }
        if !(inp.x_d.is_finite() && inp.dx_d.is_finite() && inp.ddx_d.is_finite()) {
            f |= fault::REF_NON_FINITE;
        } else if inp.x_d.abs() > half + 0.005 || inp.dx_d.abs() > 10.0 || inp.ddx_d.abs() > 1e4 {
            f |= fault::REF_OUT_OF_RANGE;
        }
        f
    }

    /// One control step at the sampling instant of `inp`: propagates the velocity
    /// estimator and the observer over the last period (with the command that was held
    /// over it), then runs the control law and the adaptation. Returns the valve voltage,
    /// V. Never allocates or panics; an unusable input returns the neutral voltage and sets
    /// `state.fault` without touching any other state.
    pub fn step(&self, st: &mut ControllerState, inp: &ControllerInput) -> f64 {
        let mut faults = self.input_faults(inp);
        if faults == 0 && self.stale_limit > 0 {
            // A piston resting on an end stop legitimately reads the same value.
            let on_stop = inp.x.abs() >= 0.5 * self.params.L_c - 5e-4;
            if st.started && !on_stop && inp.x == st.x_prev && inp.dx_d.abs() > fault::STALE_SPEED {
                st.stale += 1;
            } else {
                st.stale = 0;
            }
            if st.stale >= self.stale_limit {
                faults = fault::X_STALE;
            }
        }
        if faults != 0 {
            return Self::fault_step(st, faults);
        }
        // The step runs on a local copy, committed only when every output is finite (an
        // unusable result leaves the state as it was). On a local the compiler keeps the
        // state in registers; a saved copy for a rollback cost a fifth of the step
        // (measured: 144 vs 112 ns).
        let mut next = *st;
        let u = self.healthy_step(&mut next, inp);
        let o = &next.observer;
        if u.is_finite()
            && next.q_d.is_finite()
            && o.p_a.is_finite()
            && o.p_l.is_finite()
            && next.x2d.is_finite()
            && next.sd.is_finite()
            && next.zd.is_finite()
            && next.v_hat.is_finite()
            && next.b_hat.is_finite()
            && next.F_f_hat.is_finite()
            && next.d_f_hat.is_finite()
        {
            *st = next;
            u
        } else {
            Self::fault_step(st, fault::NUMERIC)
        }
    }

    /// A step that cannot use its input: neutral valve, flags set, nothing else touched.
    fn fault_step(st: &mut ControllerState, faults: u32) -> f64 {
        st.steps += 1;
        st.gap += 1;
        st.fault = faults;
        st.fault_count += 1;
        st.a_u = 0.0;
        st.u = U_NEUTRAL;
        st.saturated = false;
        U_NEUTRAL
    }

    #[inline(always)]
    fn healthy_step(&self, st: &mut ControllerState, inp: &ControllerInput) -> f64 {
        st.steps += 1;
        st.fault = 0;
        let p = &self.params;
        let x = inp.x.clamp(-0.5 * p.L_c, 0.5 * p.L_c);
        let dt = self.dt;

        // Time since the last valid sample: one period, or more after faulty steps. After
        // a gap the DSC filters restart on their inputs (as at t = 0): their held outputs
        // would otherwise turn the jump of the inputs into a derivative spike.
        let elapsed = dt * (st.gap + 1) as f64;
        let restart = !st.started || st.gap > 0;
        // The feedback position: the measurement, or (extension) its notch-filtered value;
        // the notch restarts on its input with the other filters.
        let x_fb = match self.notch {
            None => x,
            Some((b0, b1, a2)) => {
                let n = &mut st.notch;
                if restart {
                    *n = [x; 4];
                }
                let y = b0 * x + b1 * n[0] + b0 * n[1] - b1 * n[2] - a2 * n[3];
                *n = [x, n[0], y, n[2]];
                y
            }
        };
        if st.started && st.gap > 0 {
            // Back from a fault: restart the velocity estimate on the chord over the gap.
            st.v_hat = (x - st.x_prev) / elapsed;
            st.x_hat = x_fb;
        } else if st.started {
            // Velocity: alpha-beta filter on the sampled (feedback) position.
            let x_pred = st.x_hat + dt * st.v_hat;
            let r = x_fb - x_pred;
            st.x_hat = x_pred + self.alpha * r;
            st.v_hat += self.beta_dt * r;
        }
        if st.started {
            if self.kind == ControllerKind::Dsc {
                // Observer over the last period (or the gap since the last valid sample,
                // during which the valve was held neutral): the chord of the sampled
                // position is its exact mean velocity, and the midpoint its mean volume;
                // the work term then telescopes, so position noise cannot drift it.
                let obs_in = ObserverInput {
                    v_a: p.chamber_volume(0.5 * (x + st.x_prev)),
                    v: (x - st.x_prev) / elapsed,
                    p_v: 0.5 * (inp.p + st.p_prev),
                    a_u: st.a_u,
                    injection: self.gains.obs_injection,
                };
                observer_step(
                    p,
                    &self.valve,
                    self.rt,
                    self.k_a,
                    &obs_in,
                    &mut st.observer,
                    elapsed,
                );
            }
        } else {
            st.x_hat = x_fb;
            st.v_hat = 0.0;
        }
        st.x_prev = x;
        st.p_prev = inp.p;
        st.gap = 0;

        let g = &self.gains;
        let v = st.v_hat;
        let first = restart;
        st.started = true;

        // Step 1 (Eq. 12-13): virtual velocity through its filter.
        st.e1 = x_fb - inp.x_d;
        // (Extension `ref_lead`: the velocity feedforward previewed by a transport delay.)
        let x2bar = if g.ref_lead == 0.0 {
            inp.dx_d
        } else {
            inp.dx_d + g.ref_lead * inp.ddx_d
        } - g.k1 * st.e1;
        let (x2d, dx2d) = filter_step(&mut st.x2d, x2bar, self.f1, self.r1, first);

        // Step 2 (Eq. 15-20): virtual chamber pressure, adaptation with projection, filter.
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
                (1.0 - g.friction_ref) * v + g.friction_ref * (x2d + g.friction_lead * inp.ddx_d),
            )
        };
        let sbar = ((self.load + st.b_hat * v + st.F_f_hat * s_f + st.d_f_hat) * self.inv_m + dx2d
            - (g.k2 + self.robust) * st.s1)
            * self.inv_a_bar;
        let rate = -st.s1 * self.inv_m;
        st.b_hat = (st.b_hat + dt * g.gamma1 * v * rate).clamp(g.b_min, g.b_max);
        st.F_f_hat = (st.F_f_hat + dt * g.gamma2 * s_f_v * rate).clamp(g.F_f_min, g.F_f_max);
        st.d_f_hat = (st.d_f_hat + dt * g.gamma3 * rate).clamp(g.d_f_min, g.d_f_max);
        let (sd, dsd) = filter_step(&mut st.sd, sbar, self.f2, self.r2, first);

        let v_a = p.chamber_volume(x);
        // Steps 3-4: the wanted valve flow, and the pressure the valve works against.
        let (q_d, p_port) = match self.kind {
            ControllerKind::Dsc => {
                let ObserverState { p_a, p_l } = st.observer;
                let rta = self.rt * self.k_a * inp.p;
                // Step 3 (Eq. 21-23, E4): virtual line pressure, filter.
                st.s2 = p_a - sd;
                // z_bar = (V_a/rta) ((rta/V_a + A_a v/V_a) p_a + ds_d - k3 s2), one division.
                let zbar = ((rta + p.A_a * v) * p_a + v_a * (dsd - g.k3 * st.s2)) / rta;
                let (zd, dzd) = filter_step(&mut st.zd, zbar, self.f3, self.r3, first);
                // Step 4 (Eq. 24-25, E5): wanted valve mass flow.
                st.s3 = p_l - zd;
                let a = self.k_a * inp.p;
                let q = a * (p_l - p_a) + self.vl_rt * (dzd - g.k4 * st.s3);
                (q, p_l)
            }
            ControllerKind::NoLineCompensation => {
                // Section 7: one volume V_a + V_l at the measured p_a.
                let p_a = inp.p;
                let vol = v_a + p.V_l;
                st.s2 = p_a - sd;
                st.s3 = 0.0;
                let q = vol / self.rt * (dsd - g.k3 * st.s2 + p.A_a * v / vol * p_a);
                (q, p_a)
            }
        };
        st.q_d = q_d;

        // Step 5 (Eq. 26): orifice area for q_d, saturated; voltage.
        let k = if q_d > 0.0 {
            self.valve.k_q(p.p_s, p_port.min(p.p_s))
        } else {
            self.valve.k_q(p_port.max(p.p_0), p.p_0)
        };
        let wanted = if k > 0.0 {
            q_d / k
        } else {
            // No pressure difference in the wanted direction: open fully that way.
            q_d.signum() * f64::INFINITY
        };
        st.saturated = wanted.is_nan() || wanted.abs() >= p.A_max;
        st.a_u = if wanted.is_nan() {
            0.0
        } else {
            wanted.clamp(-p.A_max, p.A_max)
        };
        st.u = self.valve.voltage_from_area(st.a_u);
        st.u
    }
}

/// Coefficients `(b0, b1, a2)` of a second-order notch at `freq` Hz with quality factor
/// `q` for the period `dt` (bilinear transform prewarped at `freq`, unit gain at DC and at
/// Nyquist, zero gain at `freq`); `None` when `freq` is 0 (`Controller::new` refuses a
/// notch at or above 0.45/dt).
fn notch_coefficients(freq: f64, q: f64, dt: f64) -> Option<(f64, f64, f64)> {
    if !(freq > 0.0 && freq * dt < 0.45) {
        return None;
    }
    let k = (std::f64::consts::PI * freq * dt).tan();
    let norm = 1.0 / (1.0 + k / q + k * k);
    Some((
        (1.0 + k * k) * norm,
        2.0 * (k * k - 1.0) * norm,
        (1.0 - k / q + k * k) * norm,
    ))
}

/// One step of the first-order filter `tau y' + y = ybar` discretised exactly for a held
/// input (MODEL.md section 6): returns the output at this sample and its derivative
/// `(ybar - y)/tau` (`rate = 1/tau`), both before the update; `first` sets `y(0) = ybar(0)`.
#[inline]
fn filter_step(y: &mut f64, ybar: f64, factor: f64, rate: f64, first: bool) -> (f64, f64) {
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
        let (out, slope) = filter_step(&mut y, 3.5, factor, 1.0 / tau, true);
        assert_eq!((out, slope, y), (3.5, 0.0, 3.5));
        for _ in 0..100 {
            let (out, slope) = filter_step(&mut y, 3.5, factor, 1.0 / tau, false);
            assert_eq!((out, slope), (3.5, 0.0));
        }
        // A step of the input: the samples follow 1 - exp(-t/tau) exactly.
        for k in 1..=20 {
            filter_step(&mut y, 4.5, factor, 1.0 / tau, false);
            let exact = 4.5 - (-(k as f64) * 1e-3 / tau).exp();
            assert!((y - exact).abs() < 1e-14, "k {k}: {y} vs {exact}");
        }
    }

    fn controller(kind: ControllerKind) -> Controller {
        Controller::new(PlantParams::default(), DscGains::default(), kind, 1e-3).unwrap()
    }

    /// The notch's frequency response from its coefficients: unit gain at DC and at
    /// Nyquist, zero at the centre, -3 dB at `f0 (sqrt(1 + 1/(4 q^2)) -+ 1/(2 q))`.
    #[test]
    fn notch_has_its_designed_response() {
        let (f0, q, dt) = (7.0, 0.7, 1e-3);
        let (b0, b1, a2) = notch_coefficients(f0, q, dt).unwrap();
        let gain = |f: f64| {
            let w = 2.0 * std::f64::consts::PI * f * dt;
            // H(z) = (b0 + b1 z^-1 + b0 z^-2) / (1 + b1 z^-1 + a2 z^-2) on the unit circle.
            let (c1, s1, c2, s2) = (w.cos(), w.sin(), (2.0 * w).cos(), (2.0 * w).sin());
            let num = ((b0 + b1 * c1 + b0 * c2).powi(2) + (b1 * s1 + b0 * s2).powi(2)).sqrt();
            let den = ((1.0 + b1 * c1 + a2 * c2).powi(2) + (b1 * s1 + a2 * s2).powi(2)).sqrt();
            num / den
        };
        assert!((gain(0.0) - 1.0).abs() < 1e-12);
        assert!((gain(500.0) - 1.0).abs() < 1e-9);
        assert!(gain(f0) < 1e-9, "gain at f0 {}", gain(f0));
        let half = 1.0 / (2.0 * q);
        let root = (1.0 + half * half).sqrt();
        for edge in [f0 * (root - half), f0 * (root + half)] {
            // The analogue edges; the bilinear map moves them by under 1 % at these rates.
            assert!(
                (gain(edge) - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.01,
                "{edge}"
            );
        }
        assert!(notch_coefficients(0.0, q, dt).is_none());
        // A notch the sampling cannot represent is refused, naming the field.
        let gains = DscGains {
            notch_freq: 100.0,
            ..DscGains::default()
        };
        let err =
            Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 0.005).unwrap_err();
        assert_eq!(err.field, "notch_freq");
        assert!(Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).is_ok());
    }

    /// With the notch on, a position oscillating at the notch frequency about the
    /// reference leaves (after the transient) almost no tracking error; without it the
    /// error is the oscillation. The observer still sees the raw position (its volume).
    #[test]
    fn notch_removes_its_frequency_from_the_feedback_only() {
        let f0 = 8.0;
        let run = |notch_freq: f64| {
            let gains = DscGains {
                notch_freq,
                notch_q: 1.0,
                ..DscGains::default()
            };
            let c =
                Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).unwrap();
            let mut st = c.initial_state(2.8e5).unwrap();
            let mut worst = 0.0f64;
            for k in 0..3000 {
                let t = k as f64 * 1e-3;
                let x = 0.01 + 0.002 * (2.0 * std::f64::consts::PI * f0 * t).sin();
                let inp = ControllerInput {
                    x,
                    p: 2.8e5,
                    x_d: 0.01,
                    dx_d: 0.0,
                    ddx_d: 0.0,
                };
                c.step(&mut st, &inp);
                assert_eq!(st.x_prev, x, "the observer's position is the raw one");
                if k > 2000 {
                    worst = worst.max(st.e1.abs());
                }
            }
            worst
        };
        let (off, on) = (run(0.0), run(f0));
        assert!(off > 0.0019, "without the notch: {off}");
        assert!(on < 0.02 * off, "with the notch: {on} vs {off}");
    }

    /// A step whose result is not finite is undone: the state is the one before the step
    /// but for the fault bookkeeping and the neutral command, and the next usable step
    /// continues from it exactly as if the faulty one had been an input fault.
    #[test]
    fn a_non_finite_step_is_undone() {
        let c = controller(ControllerKind::Dsc);
        let inp = |k: usize| ControllerInput {
            x: 0.01 + 1e-5 * k as f64,
            p: 3.0e5,
            x_d: 0.012,
            dx_d: 0.01,
            ddx_d: 0.0,
        };
        let mut st = c.initial_state(2.8e5).unwrap();
        for k in 0..20 {
            c.step(&mut st, &inp(k));
        }
        assert_eq!(st.fault, 0);
        // An estimate at the edge of the f64 range overflows in the observer's update.
        st.observer.p_a = f64::MAX;
        let before = st;
        let u = c.step(&mut st, &inp(20));
        assert_eq!(u, U_NEUTRAL);
        assert_eq!(st.fault, fault::NUMERIC);
        let expected = ControllerState {
            steps: before.steps + 1,
            gap: before.gap + 1,
            fault: fault::NUMERIC,
            fault_count: before.fault_count + 1,
            a_u: 0.0,
            u: U_NEUTRAL,
            saturated: false,
            ..before
        };
        assert_eq!(st, expected);
        // The same state after an input fault instead: the continuations are identical.
        let mut other = before;
        let bad = ControllerInput {
            x: f64::NAN,
            ..inp(20)
        };
        c.step(&mut other, &bad);
        other.fault = fault::NUMERIC;
        assert_eq!(other, st);
    }

    /// `ref_lead` is exactly the velocity feedforward previewed by `ref_lead ddx_d`: a
    /// controller with the lead equals one without it fed `dx_d + ref_lead ddx_d`, bit for
    /// bit (the acceleration is otherwise unused with `friction_ref = 0`).
    #[test]
    fn ref_lead_previews_the_velocity_feedforward() {
        let lead = 0.03;
        let base = DscGains {
            friction_ref: 0.0,
            friction_lead: 0.0,
            ..DscGains::default()
        };
        let make = |g: DscGains| {
            Controller::new(PlantParams::default(), g, ControllerKind::Dsc, 1e-3).unwrap()
        };
        let (with, without) = (
            make(DscGains {
                ref_lead: lead,
                ..base
            }),
            make(base),
        );
        let (mut a, mut b) = (
            with.initial_state(2e5).unwrap(),
            without.initial_state(2e5).unwrap(),
        );
        for k in 0..500 {
            let t = k as f64 * 1e-3;
            let (x_d, dx_d, ddx_d) = (0.03 * t.sin(), 0.03 * t.cos(), -0.03 * t.sin());
            let inp = ControllerInput {
                x: 0.9 * x_d,
                p: 2.5e5,
                x_d,
                dx_d,
                ddx_d,
            };
            let ua = with.step(&mut a, &inp);
            let ub = without.step(
                &mut b,
                &ControllerInput {
                    dx_d: dx_d + lead * ddx_d,
                    ..inp
                },
            );
            assert_eq!(ua.to_bits(), ub.to_bits(), "step {k}");
        }
        assert_eq!(a, b);
    }

    #[test]
    fn projection_keeps_estimates_in_bounds() {
        // Large adaptation rates and wild errors: estimates must stay within bounds.
        let gains = DscGains {
            gamma1: 1e6,
            gamma2: 1e6,
            gamma3: 1e6,
            ..DscGains::default()
        };
        let c = Controller::new(PlantParams::default(), gains, ControllerKind::Dsc, 1e-3).unwrap();
        let mut st = c.initial_state(2e5).unwrap();
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut lo_b, mut hi_b) = (false, false);
        for _ in 0..5000 {
            let inp = ControllerInput {
                x: 0.07 * (2.0 * next() - 1.0),
                p: 1e5 + 5e5 * next(),
                x_d: 0.07 * (2.0 * next() - 1.0),
                dx_d: 0.5 * (2.0 * next() - 1.0),
                ddx_d: 0.0,
            };
            let u = c.step(&mut st, &inp);
            assert!((0.0..=10.0).contains(&u));
            let g = c.gains();
            assert!(g.b_min <= st.b_hat && st.b_hat <= g.b_max);
            assert!(g.F_f_min <= st.F_f_hat && st.F_f_hat <= g.F_f_max);
            assert!(g.d_f_min <= st.d_f_hat && st.d_f_hat <= g.d_f_max);
            lo_b |= st.b_hat == g.b_min;
            hi_b |= st.b_hat == g.b_max;
        }
        assert!(
            lo_b && hi_b,
            "the test must drive the estimates onto both bounds"
        );
    }

    #[test]
    fn bad_measurements_give_neutral_and_hold_state() {
        let c = controller(ControllerKind::Dsc);
        let mut st = c.initial_state(2e5).unwrap();
        let good = ControllerInput {
            x: 0.01,
            p: 3e5,
            x_d: 0.0,
            dx_d: 0.0,
            ddx_d: 0.0,
        };
        c.step(&mut st, &good);
        let before = st;
        for (bad, flag) in [
            (
                ControllerInput {
                    x: f64::NAN,
                    ..good
                },
                fault::X_NON_FINITE,
            ),
            (ControllerInput { x: 0.5, ..good }, fault::X_OUT_OF_RANGE),
            (ControllerInput { p: -1.0, ..good }, fault::P_INVALID),
            (
                ControllerInput {
                    x_d: f64::INFINITY,
                    ..good
                },
                fault::REF_NON_FINITE,
            ),
        ] {
            let u = c.step(&mut st, &bad);
            assert_eq!(u, U_NEUTRAL);
            assert_eq!(st.fault, flag);
            assert_eq!(st.observer, before.observer);
            assert_eq!(
                (st.b_hat, st.x2d, st.sd, st.zd),
                (before.b_hat, before.x2d, before.sd, before.zd)
            );
        }
        c.step(&mut st, &good);
        assert_eq!(st.fault, 0);
        assert_eq!(st.fault_count, 4);
    }

    #[test]
    fn kind_names_round_trip() {
        for name in ControllerKind::NAMES {
            assert_eq!(ControllerKind::from_name(name).unwrap().name(), *name);
        }
        assert!(ControllerKind::from_name("pid")
            .unwrap_err()
            .allowed
            .contains("dsc"));
        let _ = controller(ControllerKind::NoLineCompensation);
    }
}
