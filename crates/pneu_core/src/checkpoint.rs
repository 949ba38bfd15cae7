//! Checkpoints: the mutable state of a controller or a plant as a fixed-layout byte string
//! (little-endian, with a magic tag and a format version), so that a real-time host that
//! restarts resumes where it was, bit for bit, with or without Python.
//!
//! A plant checkpoint stores the state only. A controller checkpoint also stores the kind
//! of control law and the control period it was written with, and restoring checks them
//! (and that every estimate is finite) against the controller it goes into: the rest of
//! the immutable model (`PlantParams`, `DscGains`) is configuration the host already has.
//! Restoring into a model built from the same configuration continues exactly as the
//! uninterrupted run would have.

use crate::controller::estimator::{NotchState, VelocityState};
use crate::controller::{Controller, ControllerKind, ControllerState, LineState, LINE_WORDS};
use crate::error::ParameterError;
use crate::observer::ObserverState;
use crate::plant::PlantState;

/// Tag and version of a controller checkpoint (version 03: kind and `dt` in the header;
/// 04: the line-preview law's state appended).
pub const CONTROLLER_MAGIC: [u8; 8] = *b"PNEUCS04";
/// Tags of older controller checkpoints, refused with a message saying so.
const OLD_CONTROLLER_MAGICS: [[u8; 8]; 3] = [*b"PNEUCS01", *b"PNEUCS02", *b"PNEUCS03"];
/// Tag and version of a plant checkpoint.
pub const PLANT_MAGIC: [u8; 8] = *b"PNEUPS01";

/// Length of a controller checkpoint, bytes.
pub const CONTROLLER_BYTES: usize = 8 + 8 * (32 + LINE_WORDS);
/// Length of a plant checkpoint, bytes.
pub const PLANT_BYTES: usize = 8 + 8 * 5;

struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: [u8; 8]) {
        if let Some(slot) = self.buf.get_mut(self.at..self.at + 8) {
            slot.copy_from_slice(&bytes);
        }
        self.at += 8;
    }
    fn f64(&mut self, v: f64) {
        self.put(v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.put(v.to_le_bytes());
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self) -> [u8; 8] {
        let mut out = [0u8; 8];
        if let Some(src) = self.buf.get(self.at..self.at + 8) {
            out.copy_from_slice(src);
        }
        self.at += 8;
        out
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
}

fn check_header(
    bytes: &[u8],
    magic: &[u8; 8],
    len: usize,
    what: &str,
) -> Result<(), ParameterError> {
    let tag = bytes.get(..8).unwrap_or(&[]);
    if OLD_CONTROLLER_MAGICS.iter().any(|m| tag == &m[..]) {
        return Err(ParameterError::other(
            "checkpoint",
            format!("format {:?}", String::from_utf8_lossy(tag)),
            format!(
                "a {what} checkpoint of format {:?} (older formats, without the controller \
                 kind and dt, are no longer read: write it again with this version)",
                String::from_utf8_lossy(magic)
            ),
        ));
    }
    if tag != &magic[..] {
        return Err(ParameterError::other(
            "checkpoint",
            format!(
                "tag {:?}",
                String::from_utf8_lossy(bytes.get(..8).unwrap_or(&[]))
            ),
            format!(
                "a {what} checkpoint tagged {:?}",
                String::from_utf8_lossy(magic)
            ),
        ));
    }
    if bytes.len() != len {
        return Err(ParameterError::other(
            "checkpoint",
            format!("{} bytes", bytes.len()),
            format!("a {what} checkpoint of {len} bytes"),
        ));
    }
    Ok(())
}

fn kind_code(kind: ControllerKind) -> u64 {
    match kind {
        ControllerKind::Dsc => 0,
        ControllerKind::NoLineCompensation => 1,
        ControllerKind::LinePreview => 2,
    }
}

fn kind_from_code(code: u64) -> Option<ControllerKind> {
    match code {
        0 => Some(ControllerKind::Dsc),
        1 => Some(ControllerKind::NoLineCompensation),
        2 => Some(ControllerKind::LinePreview),
        _ => None,
    }
}

impl Controller {
    /// The state as `CONTROLLER_BYTES` bytes, tagged with this controller's kind and `dt`.
    pub fn checkpoint(&self, state: &ControllerState) -> [u8; CONTROLLER_BYTES] {
        state.encode(kind_code(self.kind()), self.dt())
    }

    /// Restores a state written by [`Controller::checkpoint`]. Refused: a wrong length,
    /// tag or format version, a checkpoint of another controller kind or another `dt`
    /// (bit for bit), and non-finite values or non-positive observer pressures.
    pub fn restore(&self, bytes: &[u8]) -> Result<ControllerState, ParameterError> {
        let (code, dt, s) = ControllerState::decode(bytes)?;
        match kind_from_code(code) {
            Some(k) if k == self.kind() => {}
            other => {
                return Err(ParameterError::other(
                    "checkpoint",
                    format!(
                        "a checkpoint of controller {}",
                        other.map_or("(unknown kind)", |k| k.name())
                    ),
                    format!("a checkpoint of controller {}", self.kind().name()),
                ))
            }
        }
        if dt.to_bits() != self.dt().to_bits() {
            return Err(ParameterError::other(
                "checkpoint",
                format!("a checkpoint written with dt = {dt:e} s"),
                format!("a checkpoint of a controller with dt = {:e} s", self.dt()),
            ));
        }
        let values = s.float_fields();
        if let Some((name, v)) = values.iter().find(|(_, v)| !v.is_finite()) {
            return Err(ParameterError::new(
                format!("checkpoint.{name}"),
                *v,
                "a finite value",
            ));
        }
        if let Some((i, v)) = s
            .line
            .to_words()
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(ParameterError::new(
                format!("checkpoint.line[{i}]"),
                *v,
                "a finite value",
            ));
        }
        for (name, v) in [("p_a_hat", s.observer.p_a), ("p_l_hat", s.observer.p_l)] {
            if v <= 0.0 {
                return Err(ParameterError::new(
                    format!("checkpoint.{name}"),
                    v,
                    "a pressure > 0 Pa",
                ));
            }
        }
        Ok(s)
    }
}

impl ControllerState {
    /// The floating-point fields by name (as `Controller.state` names them).
    fn float_fields(&self) -> [(&'static str, f64); 23] {
        [
            ("x_prev", self.x_prev),
            ("p_prev", self.p_prev),
            ("x_hat", self.velocity.x_hat),
            ("notch.x1", self.notch.x1),
            ("notch.x2", self.notch.x2),
            ("notch.y1", self.notch.y1),
            ("notch.y2", self.notch.y2),
            ("v_hat", self.velocity.v_hat),
            ("p_a_hat", self.observer.p_a),
            ("p_l_hat", self.observer.p_l),
            ("x2d", self.x2d),
            ("sd", self.sd),
            ("zd", self.zd),
            ("b_hat", self.b_hat),
            ("F_f_hat", self.F_f_hat),
            ("d_f_hat", self.d_f_hat),
            ("e1", self.e1),
            ("s1", self.s1),
            ("s2", self.s2),
            ("s3", self.s3),
            ("q_d", self.q_d),
            ("A_u", self.a_u),
            ("u", self.u),
        ]
    }

    /// The state as `CONTROLLER_BYTES` bytes with the header words `kind` and `dt`.
    fn encode(&self, kind: u64, dt: f64) -> [u8; CONTROLLER_BYTES] {
        let mut buf = [0u8; CONTROLLER_BYTES];
        buf[..8].copy_from_slice(&CONTROLLER_MAGIC);
        let mut w = Writer {
            buf: &mut buf,
            at: 8,
        };
        w.u64(kind);
        w.f64(dt);
        w.u64(self.steps);
        w.u64(self.started as u64);
        for v in [
            self.x_prev,
            self.p_prev,
            self.velocity.x_hat,
            self.notch.x1,
            self.notch.x2,
            self.notch.y1,
            self.notch.y2,
            self.velocity.v_hat,
            self.observer.p_a,
            self.observer.p_l,
            self.x2d,
            self.sd,
            self.zd,
            self.b_hat,
            self.F_f_hat,
            self.d_f_hat,
            self.e1,
            self.s1,
            self.s2,
            self.s3,
            self.q_d,
            self.a_u,
            self.u,
        ] {
            w.f64(v);
        }
        w.u64(self.saturated as u64);
        w.u64(self.fault as u64);
        w.u64(self.fault_count);
        w.u64(self.gap);
        w.u64(self.stale);
        for v in self.line.to_words() {
            w.f64(v);
        }
        buf
    }

    /// `(kind, dt, state)` of a checkpoint; a wrong length or tag is an error.
    #[allow(non_snake_case)]
    fn decode(bytes: &[u8]) -> Result<(u64, f64, Self), ParameterError> {
        check_header(bytes, &CONTROLLER_MAGIC, CONTROLLER_BYTES, "controller")?;
        let mut r = Reader { buf: bytes, at: 8 };
        let kind = r.u64();
        let dt = r.f64();
        let steps = r.u64();
        let started = r.u64() != 0;
        let mut f = [0.0f64; 23];
        for v in f.iter_mut() {
            *v = r.f64();
        }
        let [x_prev, p_prev, x_hat, x1, x2, y1, y2, v_hat, p_a, p_l, x2d, sd, zd, b_hat, F_f_hat, d_f_hat, e1, s1, s2, s3, q_d, a_u, u] =
            f;
        let saturated = r.u64() != 0;
        let fault = r.u64() as u32;
        let fault_count = r.u64();
        let gap = r.u64();
        let stale = r.u64();
        let mut words = [0.0f64; LINE_WORDS];
        for v in words.iter_mut() {
            *v = r.f64();
        }
        let line = LineState::from_words(&words).ok_or_else(|| {
            ParameterError::other(
                "checkpoint",
                "a line-preview state with an invalid delay-line index",
                "a checkpoint written by Controller::checkpoint",
            )
        })?;
        let state = Self {
            steps,
            started,
            x_prev,
            p_prev,
            notch: NotchState { x1, x2, y1, y2 },
            velocity: VelocityState { x_hat, v_hat },
            observer: ObserverState { p_a, p_l },
            x2d,
            sd,
            zd,
            b_hat,
            F_f_hat,
            d_f_hat,
            e1,
            s1,
            s2,
            s3,
            q_d,
            a_u,
            u,
            saturated,
            fault,
            fault_count,
            gap,
            stale,
            line,
        };
        Ok((kind, dt, state))
    }
}

impl PlantState {
    /// The state as `PLANT_BYTES` bytes.
    pub fn to_bytes(&self) -> [u8; PLANT_BYTES] {
        let mut buf = [0u8; PLANT_BYTES];
        buf[..8].copy_from_slice(&PLANT_MAGIC);
        let mut w = Writer {
            buf: &mut buf,
            at: 8,
        };
        for v in [self.t, self.x, self.v, self.p_a, self.p_l] {
            w.f64(v);
        }
        buf
    }

    /// Restores a state written by `to_bytes`; a wrong length or tag is an error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ParameterError> {
        check_header(bytes, &PLANT_MAGIC, PLANT_BYTES, "plant")?;
        let mut r = Reader { buf: bytes, at: 8 };
        Ok(Self {
            t: r.f64(),
            x: r.f64(),
            v: r.f64(),
            p_a: r.f64(),
            p_l: r.f64(),
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::*;

    /// A loop checkpointed at step k and resumed from the bytes equals the uninterrupted
    /// loop bit for bit, with the default gains and with every stateful extension on (the
    /// notch's history is part of the checkpoint).
    #[test]
    fn resume_is_bit_identical() {
        resume_is_bit_identical_with(DscGains::default(), ControllerKind::Dsc);
        resume_is_bit_identical_with(
            DscGains {
                notch_freq: 8.0,
                ref_lead: 0.03,
                obs_injection: 100.0,
                ..DscGains::default()
            },
            ControllerKind::Dsc,
        );
        // The line-preview law: its delay line, covariance and filters are in the bytes
        // (a checkpoint at step 1234 is mid-motion, the estimator learning).
        resume_is_bit_identical_with(DscGains::default(), ControllerKind::LinePreview);
    }

    fn resume_is_bit_identical_with(gains: DscGains, kind: ControllerKind) {
        let params = PlantParams::default();
        let plant = LumpedPlant::new(params, Integrator::default()).unwrap();
        let ctrl = Controller::new(params, gains, kind, 1e-3).unwrap();
        let r = Reference::sine();
        let run = |cs: &mut ControllerState,
                   ps: &mut PlantState,
                   from: usize,
                   to: usize,
                   log: &mut Vec<u64>| {
            for k in from..to {
                let s = r.at(k, 1e-3);
                let m = plant.measure(ps);
                let u = ctrl.step(
                    cs,
                    &ControllerInput {
                        x: m.x,
                        p_v: m.p_v,
                        p_a: f64::NAN,
                        x_d: s.x,
                        dx_d: s.dx,
                        ddx_d: s.ddx,
                    },
                );
                plant.step(ps, u, 1e-3).unwrap();
                log.push(u.to_bits());
                log.push(ps.x.to_bits());
            }
        };
        let (mut cs, mut ps) = (
            ctrl.initial_state(2e5).unwrap(),
            plant.rest_state(-0.0625).unwrap(),
        );
        let mut whole = Vec::new();
        run(&mut cs, &mut ps, 0, 3000, &mut whole);

        let (mut cs, mut ps) = (
            ctrl.initial_state(2e5).unwrap(),
            plant.rest_state(-0.0625).unwrap(),
        );
        let mut split = Vec::new();
        run(&mut cs, &mut ps, 0, 1234, &mut split);
        let (cb, pb) = (ctrl.checkpoint(&cs), ps.to_bytes());
        let (mut cs2, mut ps2) = (
            ctrl.restore(&cb).unwrap(),
            PlantState::from_bytes(&pb).unwrap(),
        );
        assert_eq!(cs2, cs);
        assert_eq!(ps2, ps);
        run(&mut cs2, &mut ps2, 1234, 3000, &mut split);
        assert_eq!(whole, split);
    }

    #[test]
    fn bad_checkpoints_are_refused() {
        let ps = PlantState {
            t: 0.0,
            x: 0.0,
            v: 0.0,
            p_a: 3e5,
            p_l: 3e5,
        };
        let b = ps.to_bytes();
        assert!(PlantState::from_bytes(&b[..20]).is_err());
        let ctrl = Controller::new(
            PlantParams::default(),
            DscGains::default(),
            ControllerKind::Dsc,
            1e-3,
        )
        .unwrap();
        assert!(ctrl.restore(&b).is_err());
        let mut bad = b;
        bad[0] = b'X';
        assert_eq!(
            PlantState::from_bytes(&bad).unwrap_err().field,
            "checkpoint"
        );
    }

    /// A controller checkpoint carries its kind, dt and format version; restore refuses
    /// another kind, another dt, an older format and non-finite estimates.
    #[test]
    fn controller_checkpoints_are_checked() {
        let p = PlantParams::default();
        let g = DscGains::default();
        let dsc = Controller::new(p, g, ControllerKind::Dsc, 1e-3).unwrap();
        let nlc = Controller::new(p, g, ControllerKind::NoLineCompensation, 1e-3).unwrap();
        let slow = Controller::new(p, g, ControllerKind::Dsc, 2e-3).unwrap();
        let cs = dsc.initial_state(2e5).unwrap();
        let b = dsc.checkpoint(&cs);
        assert_eq!(dsc.restore(&b).unwrap(), cs);
        for other in [&nlc, &slow] {
            let e = other.restore(&b).unwrap_err();
            assert_eq!(e.field, "checkpoint", "{e}");
        }
        let mut old = b;
        old[..8].copy_from_slice(b"PNEUCS02");
        assert!(dsc
            .restore(&old)
            .unwrap_err()
            .allowed
            .contains("no longer read"));
        // The b_hat word (header, kind, dt, steps, started, 13 floats before it).
        let at = 8 + 8 * (4 + 13);
        let mut nan = b;
        nan[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        assert_eq!(dsc.restore(&nan).unwrap_err().field, "checkpoint.b_hat");
        let mut neg = b;
        let at = 8 + 8 * (4 + 8);
        neg[at..at + 8].copy_from_slice(&(-1.0f64).to_le_bytes());
        assert_eq!(dsc.restore(&neg).unwrap_err().field, "checkpoint.p_a_hat");
    }
}
