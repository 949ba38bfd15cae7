//! Checkpoints: the mutable state of a controller or a plant as a fixed-layout byte string
//! (little-endian, with a magic tag and a format version), so that a real-time host that
//! restarts resumes where it was, bit for bit, with or without Python.
//!
//! A plant checkpoint stores the state only. A controller checkpoint stores the kind of
//! control law and the control period it was written with, then the frame's words around
//! the active law's: the frame's counters and filters, the law's state, the frame's valve
//! command and fault bookkeeping. Each law has its own tag and version and so its own
//! length: the DSC and the comparison law write format `PNEUCS06`, the line-preview law
//! `PNEULP03` (their plausibility monitoring and trusted estimates after the frame's
//! tail), the plant `PNEUPS02` (and the high-fidelity plant `PNEUHF02`). The controller
//! formats before the monitoring, `PNEUCS05` and `PNEULP02` (with a checksum), still
//! load: the monitoring's counters start at rest and the estimates become the trusted
//! ones. Every
//! checkpoint ends in a CRC-32C (Castagnoli, 4 bytes little-endian) of all the bytes
//! before it: a checkpoint whose checksum does not match is refused (`checkpoint`: "a
//! checksum mismatch: the bytes are corrupted"). The formats before the checksum still
//! load, without a corruption check: `PNEUCS03` (264 bytes, the layout of every
//! checkpoint before the line-preview law), `PNEULP01` and `PNEUPS01` (legacy formats:
//! their lengths differ from the new ones', so no flipped bit turns one into the other).
//! Restoring checks the tag, the length, the checksum, the kind and `dt` against the
//! controller it goes into, and every value (finite, pressures > 0, flags and indices in
//! range): the rest of the immutable model (`PlantParams`, the gains) is configuration the
//! host already has. Restoring into a model built from the same configuration continues
//! exactly as the uninterrupted run would have.

use crate::controller::dsc::DscState;
use crate::controller::line_preview::LinePreviewState;
use crate::controller::{Controller, ControllerKind, ControllerState, FrameState, LawState};
use crate::error::ParameterError;
use crate::plant::PlantState;

/// Tag and version of a checkpoint of the DSC or the comparison law (format 06: kind and
/// `dt` in the header, the plausibility monitoring and the trusted estimates after the
/// frame's tail, a CRC-32C at the end).
pub const DSC_MAGIC: [u8; 8] = *b"PNEUCS06";
/// Tag and version of a checkpoint of the line-preview law (03: with the plausibility
/// monitoring and the trusted estimates, a CRC-32C).
pub const LINE_PREVIEW_MAGIC: [u8; 8] = *b"PNEULP03";
/// The DSC format 05 (a CRC-32C, no plausibility monitoring), still read.
pub const DSC_V05_MAGIC: [u8; 8] = *b"PNEUCS05";
/// The line-preview format 02 (a CRC-32C, no plausibility monitoring), still read.
pub const LINE_PREVIEW_V02_MAGIC: [u8; 8] = *b"PNEULP02";
/// The legacy DSC format 03 (no checksum), still read: older releases wrote it.
pub const DSC_LEGACY_MAGIC: [u8; 8] = *b"PNEUCS03";
/// The legacy line-preview format 01 (no checksum), still read.
pub const LINE_PREVIEW_LEGACY_MAGIC: [u8; 8] = *b"PNEULP01";
/// Tags of older controller checkpoints, refused with a message saying so: 01 and 02
/// without the kind and `dt`, 04 the one layout every kind shared in 0.1.
const OLD_CONTROLLER_MAGICS: [[u8; 8]; 3] = [*b"PNEUCS01", *b"PNEUCS02", *b"PNEUCS04"];
/// Tag and version of a plant checkpoint (02: with a CRC-32C).
pub const PLANT_MAGIC: [u8; 8] = *b"PNEUPS02";
/// The legacy plant format 01 (no checksum), still read.
pub const PLANT_LEGACY_MAGIC: [u8; 8] = *b"PNEUPS01";

/// Bytes of the checksum that ends every checkpoint (a CRC-32C, little-endian).
pub const CHECKSUM_BYTES: usize = 4;

/// The CRC-32C (Castagnoli, reflected polynomial 0x82F63B78, initial value and final
/// XOR 0xFFFFFFFF) of `bytes`: bitwise, no table (a checkpoint is a few hundred bytes).
pub const fn crc32c(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    let mut i = 0;
    while i < bytes.len() {
        // `i < len` is the loop's condition: this index cannot be out of bounds
        #[allow(clippy::indexing_slicing)]
        let b = bytes[i];
        crc ^= b as u32;
        let mut k = 0;
        while k < 8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
            k += 1;
        }
        i += 1;
    }
    !crc
}

/// Writes the checksum of `buf[..len - 4]` into its last 4 bytes.
fn seal(buf: &mut [u8], len: usize) {
    let body = len.saturating_sub(CHECKSUM_BYTES);
    let crc = crc32c(buf.get(..body).unwrap_or(&[]));
    if let Some(tail) = buf.get_mut(body..len) {
        tail.copy_from_slice(&crc.to_le_bytes());
    }
}

/// Refuses bytes whose last 4 bytes are not the CRC-32C of the others.
pub fn check_checksum(bytes: &[u8], field: &str) -> Result<(), ParameterError> {
    let body = bytes.len().saturating_sub(CHECKSUM_BYTES);
    let stored = bytes
        .get(body..)
        .and_then(|t| <[u8; 4]>::try_from(t).ok())
        .map(u32::from_le_bytes);
    let computed = crc32c(bytes.get(..body).unwrap_or(&[]));
    if stored != Some(computed) {
        return Err(ParameterError::other(
            field,
            format!(
                "a checksum mismatch: the bytes are corrupted (stored CRC-32C {:#010x},                  computed {computed:#010x})",
                stored.unwrap_or(0)
            ),
            "a checkpoint as written, whose CRC-32C (its last 4 bytes) matches",
        ));
    }
    Ok(())
}

/// Header of a controller checkpoint: tag, kind, `dt`.
const HEADER_BYTES: usize = 8 + 8 + 8;
/// Length of a legacy (03) checkpoint of the DSC or the comparison law, bytes.
pub const DSC_LEGACY_BYTES: usize =
    HEADER_BYTES + 8 * (FrameState::LEGACY_WORDS + DscState::LEGACY_WORDS);
/// Length of a format-05 checkpoint of the DSC or the comparison law, bytes.
pub const DSC_V05_BYTES: usize = DSC_LEGACY_BYTES + CHECKSUM_BYTES;
/// Length of a checkpoint of the DSC or the comparison law, bytes.
pub const DSC_BYTES: usize =
    HEADER_BYTES + 8 * (FrameState::WORDS + DscState::WORDS) + CHECKSUM_BYTES;
/// Length of a legacy (01) checkpoint of the line-preview law, bytes.
pub const LINE_PREVIEW_LEGACY_BYTES: usize =
    HEADER_BYTES + 8 * (FrameState::LEGACY_WORDS + LinePreviewState::LEGACY_WORDS);
/// Length of a format-02 checkpoint of the line-preview law, bytes.
pub const LINE_PREVIEW_V02_BYTES: usize = LINE_PREVIEW_LEGACY_BYTES + CHECKSUM_BYTES;
/// Length of a checkpoint of the line-preview law, bytes.
pub const LINE_PREVIEW_BYTES: usize =
    HEADER_BYTES + 8 * (FrameState::WORDS + LinePreviewState::WORDS) + CHECKSUM_BYTES;
/// The longest controller checkpoint, bytes (a buffer this long holds any kind's).
pub const CONTROLLER_BYTES_MAX: usize = if DSC_BYTES > LINE_PREVIEW_BYTES {
    DSC_BYTES
} else {
    LINE_PREVIEW_BYTES
};
/// Length of a legacy (01) plant checkpoint, bytes.
pub const PLANT_LEGACY_BYTES: usize = 8 + 8 * 5;
/// Length of a plant checkpoint, bytes.
pub const PLANT_BYTES: usize = PLANT_LEGACY_BYTES + CHECKSUM_BYTES;

/// One field of a state in a checkpoint, by the kind of value it holds and so how it is
/// written and checked.
pub(crate) enum Slot<'a> {
    /// A finite float (one word).
    F64(&'a mut f64),
    /// A finite pressure > 0 Pa (one word).
    Pressure(&'a mut f64),
    /// Finite floats (one word each).
    Array(&'a mut [f64]),
    /// An index below the bound, written as an exact float (one word).
    Index(&'a mut usize, usize),
    /// A counter (one integer word).
    U64(&'a mut u64),
    /// Flags (one integer word, at most 32 bits).
    U32(&'a mut u32),
    /// A flag (one integer word, 0 or 1).
    Bool(&'a mut bool),
}

#[cfg(test)]
impl Slot<'_> {
    /// Words the slot takes.
    pub(crate) fn words(&self) -> usize {
        match self {
            Slot::Array(a) => a.len(),
            _ => 1,
        }
    }
}

/// The tag and length of a controller kind's checkpoint.
pub fn controller_format(kind: ControllerKind) -> ([u8; 8], usize) {
    match kind {
        ControllerKind::Dsc | ControllerKind::NoLineCompensation => (DSC_MAGIC, DSC_BYTES),
        ControllerKind::LinePreview => (LINE_PREVIEW_MAGIC, LINE_PREVIEW_BYTES),
    }
}

/// One format a checkpoint may have: its tag, its length and whether it ends in a
/// checksum.
type Format = ([u8; 8], usize, bool);

/// The formats a controller kind reads, the current one first: then the one before the
/// plausibility monitoring (with a checksum) and the legacy one (without).
fn controller_formats(kind: ControllerKind) -> [Format; 3] {
    match kind {
        ControllerKind::Dsc | ControllerKind::NoLineCompensation => [
            (DSC_MAGIC, DSC_BYTES, true),
            (DSC_V05_MAGIC, DSC_V05_BYTES, true),
            (DSC_LEGACY_MAGIC, DSC_LEGACY_BYTES, false),
        ],
        ControllerKind::LinePreview => [
            (LINE_PREVIEW_MAGIC, LINE_PREVIEW_BYTES, true),
            (LINE_PREVIEW_V02_MAGIC, LINE_PREVIEW_V02_BYTES, true),
            (LINE_PREVIEW_LEGACY_MAGIC, LINE_PREVIEW_LEGACY_BYTES, false),
        ],
    }
}

/// A controller checkpoint: `len()` bytes of a fixed buffer (no allocation).
#[derive(Clone, Copy)]
pub struct Checkpoint {
    buf: [u8; CONTROLLER_BYTES_MAX],
    len: usize,
}

impl Checkpoint {
    /// The checkpoint's bytes.
    pub fn as_bytes(&self) -> &[u8] {
        self.buf.get(..self.len).unwrap_or(&[])
    }
}

impl std::ops::Deref for Checkpoint {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        self.as_bytes()
    }
}

impl std::fmt::Debug for Checkpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Checkpoint({} bytes)", self.len)
    }
}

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
    fn slot(&mut self, slot: Slot<'_>) {
        match slot {
            Slot::F64(v) | Slot::Pressure(v) => self.f64(*v),
            Slot::Array(a) => a.iter().for_each(|v| self.f64(*v)),
            Slot::Index(i, _) => self.f64(*i as f64),
            Slot::U64(v) => self.u64(*v),
            Slot::U32(v) => self.u64(*v as u64),
            Slot::Bool(v) => self.u64(*v as u64),
        }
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

    /// Reads a slot's words into it, checking its values; an error names the field.
    fn slot(&mut self, name: &str, slot: Slot<'_>) -> Result<(), ParameterError> {
        let bad = |v: f64, allowed: &str| {
            Err(ParameterError::new(
                format!("checkpoint.{name}"),
                v,
                allowed,
            ))
        };
        match slot {
            Slot::F64(v) => {
                *v = self.f64();
                if !v.is_finite() {
                    return bad(*v, "a finite value");
                }
            }
            Slot::Pressure(v) => {
                *v = self.f64();
                if !(v.is_finite() && *v > 0.0) {
                    return bad(*v, "a finite pressure > 0 Pa");
                }
            }
            Slot::Array(a) => {
                for v in a.iter_mut() {
                    *v = self.f64();
                    if !v.is_finite() {
                        return bad(*v, "finite values");
                    }
                }
            }
            Slot::Index(i, bound) => {
                let v = self.f64();
                if !(v >= 0.0 && v < bound as f64 && v.fract() == 0.0) {
                    return bad(v, &format!("an index in [0, {bound})"));
                }
                *i = v as usize;
            }
            Slot::U64(v) => *v = self.u64(),
            Slot::U32(v) => {
                let w = self.u64();
                match u32::try_from(w) {
                    Ok(flags) => *v = flags,
                    Err(_) => return bad(w as f64, "flags of at most 32 bits"),
                }
            }
            Slot::Bool(v) => {
                let w = self.u64();
                if w > 1 {
                    return bad(w as f64, "a flag, 0 or 1");
                }
                *v = w == 1;
            }
        }
        Ok(())
    }
}

fn tag_text(tag: &[u8]) -> String {
    format!("{:?}", String::from_utf8_lossy(tag))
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
            format!("format {}", tag_text(tag)),
            format!(
                "a {what} checkpoint of format {} (formats PNEUCS01/02, without the \
                 controller kind and dt, and PNEUCS04, one layout for every kind, are no \
                 longer read: write it again with this version)",
                tag_text(magic)
            ),
        ));
    }
    if tag != &magic[..] {
        return Err(ParameterError::other(
            "checkpoint",
            format!("tag {}", tag_text(tag)),
            format!("a {what} checkpoint tagged {}", tag_text(magic)),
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

/// Checks a checkpoint in one of `formats` (the current one first): tag, length and,
/// for a format with one, the checksum. Returns the index of its format and the length of
/// its body (the bytes before the checksum). A tag of none names them all.
fn check_format(
    bytes: &[u8],
    formats: &[Format],
    what: &str,
) -> Result<(usize, usize), ParameterError> {
    let tag = bytes.get(..8).unwrap_or(&[]);
    let current = formats.first().map_or(*b"????????", |f| f.0);
    let found = formats.iter().position(|f| tag == &f.0[..]);
    let (index, (magic, len, sealed)) = match found.and_then(|i| Some((i, *formats.get(i)?))) {
        Some(hit) => hit,
        // An old tag gets the message saying it is no longer read.
        None if OLD_CONTROLLER_MAGICS.iter().any(|m| tag == &m[..]) => {
            return check_header(bytes, &current, 0, what).map(|()| (0, 0));
        }
        None => {
            let names: Vec<String> = formats.iter().map(|f| tag_text(&f.0)).collect();
            let (head, rest) = names
                .split_first()
                .map_or((String::new(), &[][..]), |(h, r)| (h.clone(), r));
            return Err(ParameterError::other(
                "checkpoint",
                format!("tag {}", tag_text(tag)),
                format!(
                    "a {what} checkpoint tagged {head} (or the older {}, still read)",
                    rest.join(", ")
                ),
            ));
        }
    };
    check_header(bytes, &magic, len, what)?;
    if sealed {
        check_checksum(bytes, "checkpoint")?;
        Ok((index, len - CHECKSUM_BYTES))
    } else {
        Ok((index, len))
    }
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

/// Visits the slots of a controller state in checkpoint order: the frame's head, the
/// law's words, the frame's tail, and (`ext`: the current formats) the frame's
/// plausibility monitoring and the law's trusted estimates.
fn visit(
    state: &mut ControllerState,
    ext: bool,
    mut f: impl FnMut(&'static str, Slot<'_>) -> Result<(), ParameterError>,
) -> Result<(), ParameterError> {
    let ControllerState { frame, law } = state;
    {
        let mut frame_slots = frame.slots().into_iter();
        for (name, slot) in frame_slots.by_ref().take(FrameState::HEAD) {
            f(name, slot)?;
        }
        match law {
            LawState::Dsc(s) => s.slots().into_iter().try_for_each(|(n, s)| f(n, s))?,
            LawState::LinePreview(s) => s.slots().into_iter().try_for_each(|(n, s)| f(n, s))?,
        }
        frame_slots.try_for_each(|(n, s)| f(n, s))?;
    }
    if !ext {
        return Ok(());
    }
    frame
        .ext_slots()
        .into_iter()
        .try_for_each(|(n, s)| f(n, s))?;
    match law {
        LawState::Dsc(s) => s.ext_slots().into_iter().try_for_each(|(n, s)| f(n, s)),
        LawState::LinePreview(s) => s.ext_slots().into_iter().try_for_each(|(n, s)| f(n, s)),
    }
}

impl Controller {
    /// Length of this controller's checkpoints, bytes (by kind).
    pub fn checkpoint_len(&self) -> usize {
        controller_format(self.kind()).1
    }

    /// The state as `checkpoint_len()` bytes, tagged with this controller's law, kind and
    /// `dt`. Never allocates.
    pub fn checkpoint(&self, state: &ControllerState) -> Checkpoint {
        let (magic, len) = controller_format(self.kind());
        let mut out = Checkpoint {
            buf: [0u8; CONTROLLER_BYTES_MAX],
            len,
        };
        out.buf[..8].copy_from_slice(&magic);
        let mut w = Writer {
            buf: &mut out.buf,
            at: 8,
        };
        w.u64(kind_code(self.kind()));
        w.f64(self.dt());
        let mut copy = *state;
        let _ = visit(&mut copy, true, |_, slot| {
            w.slot(slot);
            Ok(())
        });
        seal(&mut out.buf, len);
        out
    }

    /// Restores a state written by [`Controller::checkpoint`] (or a legacy checkpoint of
    /// the same law, without a checksum). Refused: a wrong length, tag or format version,
    /// a checksum mismatch (corrupted bytes), a checkpoint of another controller kind or another `dt`
    /// (bit for bit), a state of another law, and any value out of its domain (non-finite,
    /// a pressure <= 0, a flag or an index out of range), naming the field.
    pub fn restore(&self, bytes: &[u8]) -> Result<ControllerState, ParameterError> {
        let formats = controller_formats(self.kind());
        let magic = formats[0].0;
        let other = [
            DSC_MAGIC,
            LINE_PREVIEW_MAGIC,
            DSC_V05_MAGIC,
            LINE_PREVIEW_V02_MAGIC,
            DSC_LEGACY_MAGIC,
            LINE_PREVIEW_LEGACY_MAGIC,
        ]
        .into_iter()
        .find(|m| formats.iter().all(|f| f.0 != *m) && bytes.get(..8) == Some(&m[..]));
        if let Some(m) = other {
            return Err(ParameterError::other(
                "checkpoint",
                format!(
                    "a checkpoint tagged {} (another control law's)",
                    tag_text(&m)
                ),
                format!(
                    "a checkpoint of controller {}, tagged {}",
                    self.kind().name(),
                    tag_text(&magic)
                ),
            ));
        }
        let (format, body) = check_format(bytes, &formats, "controller")?;
        let mut r = Reader {
            buf: bytes.get(..body).unwrap_or(&[]),
            at: 8,
        };
        let code = r.u64();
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
        let dt = r.f64();
        if dt.to_bits() != self.dt().to_bits() {
            return Err(ParameterError::other(
                "checkpoint",
                format!("a checkpoint written with dt = {dt:e} s"),
                format!("a checkpoint of a controller with dt = {:e} s", self.dt()),
            ));
        }
        let mut state = self.initial_state(crate::scenario::OBSERVER_INIT)?;
        let current = format == 0;
        visit(&mut state, current, |name, slot| r.slot(name, slot))?;
        if !current {
            // An older format has no plausibility monitoring: its counters start at
            // rest, and the estimates it holds are the trusted ones.
            state.law.guard(crate::controller::frame::Guard::Reset);
        }
        Ok(state)
    }

    /// Each field of a state by name with its values (one for a scalar; flags, counters
    /// and indices as exact floats), in checkpoint order: the one field list the
    /// checkpoint, the bindings and the hosts share.
    pub fn state_fields(&self, state: &ControllerState, mut f: impl FnMut(&'static str, &[f64])) {
        let mut copy = *state;
        let _ = visit(&mut copy, true, |name, slot| {
            match slot {
                Slot::F64(v) | Slot::Pressure(v) => f(name, &[*v]),
                Slot::Array(a) => f(name, a),
                Slot::Index(i, _) => f(name, &[*i as f64]),
                Slot::U64(v) => f(name, &[*v as f64]),
                Slot::U32(v) => f(name, &[*v as f64]),
                Slot::Bool(v) => f(name, &[*v as u8 as f64]),
            }
            Ok(())
        });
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
        seal(&mut buf, PLANT_BYTES);
        buf
    }

    /// Restores a state written by `to_bytes` (or a legacy `PNEUPS01` one, without a
    /// checksum); a wrong length, tag or checksum is an error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ParameterError> {
        let (_, body) = check_format(
            bytes,
            &[
                (PLANT_MAGIC, PLANT_BYTES, true),
                (PLANT_LEGACY_MAGIC, PLANT_LEGACY_BYTES, false),
            ],
            "plant",
        )?;
        let mut r = Reader {
            buf: bytes.get(..body).unwrap_or(&[]),
            at: 8,
        };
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
    use super::*;
    use crate::scenario::OBSERVER_INIT;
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
        resume_is_bit_identical_with(LinePreviewGains::default(), ControllerKind::LinePreview);
        resume_is_bit_identical_with(
            LinePreviewGains {
                notch_freq: 8.0,
                ..LinePreviewGains::default()
            },
            ControllerKind::LinePreview,
        );
        resume_is_bit_identical_with(DscGains::default(), ControllerKind::NoLineCompensation);
    }

    fn resume_is_bit_identical_with(gains: impl Into<Gains>, kind: ControllerKind) {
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
                        p_a: ps.p_a,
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
        for tag in [b"PNEUCS02", b"PNEUCS04"] {
            let mut old = b.to_vec();
            old[..8].copy_from_slice(tag);
            assert!(dsc
                .restore(&old)
                .unwrap_err()
                .allowed
                .contains("no longer read"));
        }
        // The b_hat word (header, kind, dt, steps, started, 13 floats before it).
        let at = 8 + 8 * (4 + 13);
        let mut nan = b.to_vec();
        nan[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        assert!(dsc
            .restore(&nan)
            .unwrap_err()
            .value
            .contains("checksum mismatch"));
        assert_eq!(
            dsc.restore(&resealed(nan)).unwrap_err().field,
            "checkpoint.b_hat"
        );
        let mut neg = b.to_vec();
        let at = 8 + 8 * (4 + 8);
        neg[at..at + 8].copy_from_slice(&(-1.0f64).to_le_bytes());
        assert_eq!(
            dsc.restore(&resealed(neg)).unwrap_err().field,
            "checkpoint.p_a_hat"
        );
        // A flag word other than 0/1 (saturated: after the 23 floats).
        let at = 8 + 8 * (4 + 23);
        let mut flag = b.to_vec();
        flag[at..at + 8].copy_from_slice(&2u64.to_le_bytes());
        assert_eq!(
            dsc.restore(&resealed(flag)).unwrap_err().field,
            "checkpoint.saturated"
        );
        // Another law's checkpoint is refused as such, both ways.
        let lp = Controller::new(
            p,
            LinePreviewGains::default(),
            ControllerKind::LinePreview,
            1e-3,
        )
        .unwrap();
        let lb = lp.checkpoint(&lp.initial_state(OBSERVER_INIT).unwrap());
        assert_eq!(lb.len(), LINE_PREVIEW_BYTES);
        assert!(dsc
            .restore(&lb)
            .unwrap_err()
            .value
            .contains("another control law"));
        assert!(lp
            .restore(&b)
            .unwrap_err()
            .value
            .contains("another control law"));
        let mut head = lb.to_vec();
        head[8 + 8 * (2 + 10 + 5 + 64)..][..8].copy_from_slice(&64.0f64.to_le_bytes());
        assert_eq!(
            lp.restore(&resealed(head)).unwrap_err().field,
            "checkpoint.head"
        );
    }

    /// The DSC's checkpoint is format 03, the layout before the line-preview law: a
    /// checkpoint written here field by field after that format's documentation (tag,
    /// kind, dt, steps, started, 23 floats, saturated, fault, fault_count, gap, stale)
    /// restores into the fields it names.
    #[test]
    fn format_03_checkpoints_load() {
        let dsc = Controller::new(
            PlantParams::default(),
            DscGains::default(),
            ControllerKind::Dsc,
            1e-3,
        )
        .unwrap();
        let mut b = Vec::new();
        b.extend_from_slice(b"PNEUCS03");
        b.extend_from_slice(&0u64.to_le_bytes());
        b.extend_from_slice(&1e-3f64.to_le_bytes());
        b.extend_from_slice(&1234u64.to_le_bytes());
        b.extend_from_slice(&1u64.to_le_bytes());
        // x_prev, p_prev, x_hat, notch x1 x2 y1 y2, v_hat, p_a_hat, p_l_hat, x2d, sd, zd,
        // b_hat, F_f_hat, d_f_hat, e1, s1, s2, s3, q_d, A_u, u
        let floats: Vec<f64> = (0..23).map(|i| 1.0 + i as f64).collect();
        for v in &floats {
            b.extend_from_slice(&v.to_le_bytes());
        }
        for v in [1u64, 4, 7, 0, 2] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(b.len(), DSC_LEGACY_BYTES);
        let s = dsc.restore(&b).unwrap();
        let (f, d) = (s.frame, *s.dsc().unwrap());
        assert_eq!(
            (f.steps, f.started, f.x_prev, f.p_prev),
            (1234, true, 1.0, 2.0)
        );
        assert_eq!(
            (f.velocity.x_hat, f.notch.x1, f.notch.y2, f.velocity.v_hat),
            (3.0, 4.0, 7.0, 8.0)
        );
        assert_eq!(
            (d.observer.p_a, d.observer.p_l, d.x2d, d.zd),
            (9.0, 10.0, 11.0, 13.0)
        );
        assert_eq!(
            (d.b_hat, d.F_f_hat, d.d_f_hat, d.e1, d.s3),
            (14.0, 15.0, 16.0, 17.0, 20.0)
        );
        let c = f.command;
        assert_eq!((c.q_d, c.a_u, c.u, c.saturated), (21.0, 22.0, 23.0, true));
        assert_eq!((f.fault, f.fault_count, f.gap, f.stale), (4, 7, 0, 2));
        // Its estimates are the trusted ones; the plausibility counters start at rest.
        assert_eq!(d.trust.trusted, [14.0, 15.0, 16.0]);
        assert_eq!(d.trust.candidate, [14.0, 15.0, 16.0]);
        assert_eq!((f.clean, f.p_stale, f.contra, f.rejoin_len), (0, 0, 0, 0));
        // Format 05 is the same body with a CRC-32C: it loads to the same state.
        let mut v05 = b.clone();
        v05[..8].copy_from_slice(b"PNEUCS05");
        v05.extend_from_slice(&crc32c(&v05).to_le_bytes());
        assert_eq!(v05.len(), DSC_V05_BYTES);
        assert_eq!(dsc.restore(&v05).unwrap(), s);
        let mut bad = v05.clone();
        bad[100] ^= 1;
        assert!(dsc
            .restore(&bad)
            .unwrap_err()
            .value
            .contains("checksum mismatch"));
        // And it is written back in format 06: the new tag, the old body byte for byte,
        // the monitoring and the trusted estimates after it, the checksum.
        let again = dsc.checkpoint(&s);
        assert_eq!(&again[..8], b"PNEUCS06");
        assert_eq!(&again[8..DSC_LEGACY_BYTES], &b[8..]);
        assert_eq!(again.len(), DSC_BYTES);
        assert_eq!(dsc.restore(&again).unwrap(), s);
    }

    /// A line-preview checkpoint of format 02 (and 01) loads: its words restore, its
    /// estimator state becomes the trusted one, and it is written back as 03.
    #[test]
    fn line_preview_format_02_checkpoints_load() {
        let lp = Controller::new(
            PlantParams::default(),
            LinePreviewGains::default(),
            ControllerKind::LinePreview,
            1e-3,
        )
        .unwrap();
        let mut st = lp.initial_state(OBSERVER_INIT).unwrap();
        for k in 0..300 {
            let inp = ControllerInput {
                x: 1e-4 * k as f64,
                p_v: 2.8e5 + 50.0 * k as f64,
                p_a: f64::NAN,
                x_d: 1e-4 * k as f64,
                dx_d: 0.1,
                ddx_d: 0.0,
            };
            lp.step(&mut st, &inp);
        }
        let now = lp.checkpoint(&st);
        // The old layout: the same words before the monitoring, its own tag and checksum.
        let mut v02 = now[..LINE_PREVIEW_LEGACY_BYTES].to_vec();
        v02[..8].copy_from_slice(b"PNEULP02");
        let mut v01 = v02.clone();
        v01[..8].copy_from_slice(b"PNEULP01");
        v02.extend_from_slice(&crc32c(&v02).to_le_bytes());
        for old in [v02, v01] {
            let s = lp.restore(&old).unwrap();
            let (l, o) = (s.line_preview().unwrap(), st.line_preview().unwrap());
            assert_eq!((l.b_hat, l.info, l.history), (o.b_hat, o.info, o.history));
            assert_eq!(l.trust.trusted[..3], [o.b_hat, o.F_f_hat, o.d_f_hat]);
            assert_eq!(s.frame.steps, st.frame.steps);
            assert_eq!(lp.checkpoint(&s).len(), LINE_PREVIEW_BYTES);
        }
    }

    /// The word counts the layouts are sized by are those of the states' field lists.
    #[test]
    fn layouts_match_the_field_lists() {
        fn words(slots: &[(&str, Slot<'_>)]) -> usize {
            slots.iter().map(|(_, s)| s.words()).sum()
        }
        let mut f = FrameState::new();
        assert_eq!(words(&f.slots()), FrameState::LEGACY_WORDS);
        assert_eq!(words(&f.ext_slots()), FrameState::EXT_WORDS);
        let mut d = DscState::new(&DscGains::default(), 2e5);
        assert_eq!(words(&d.slots()), DscState::LEGACY_WORDS);
        assert_eq!(words(&d.ext_slots()), DscState::EXT_WORDS);
        let mut l = LinePreviewState::new(&LinePreviewGains::default());
        assert_eq!(words(&l.slots()), LinePreviewState::LEGACY_WORDS);
        assert_eq!(words(&l.ext_slots()), LinePreviewState::EXT_WORDS);
        assert_eq!(DSC_LEGACY_BYTES, 264);
        assert_eq!(DSC_V05_BYTES, 268);
        assert_eq!(DSC_BYTES, 388);
        assert_eq!(LINE_PREVIEW_V02_BYTES, 924);
        assert_eq!(LINE_PREVIEW_BYTES, 1188);
        assert_eq!(PLANT_BYTES, 52);
    }

    /// The bytes with their checksum recomputed (to reach the value checks behind it).
    fn resealed(mut b: Vec<u8>) -> Vec<u8> {
        let n = b.len();
        seal(&mut b, n);
        b
    }

    /// The CRC-32C's check value (RFC 3720, B.4) and a few known ones.
    #[test]
    fn crc32c_matches_the_standard() {
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
        assert_eq!(crc32c(&[0xFFu8; 32]), 0x62A8_AB43);
    }

    /// Every single-bit flip of a checkpoint is refused: each controller kind's, the
    /// lumped plant's and the high-fidelity plant's (exhaustive over the bits).
    #[test]
    fn every_single_bit_flip_is_refused() {
        let p = PlantParams::default();
        let kinds: [(Gains, ControllerKind); 3] = [
            (DscGains::default().into(), ControllerKind::Dsc),
            (
                DscGains::default().into(),
                ControllerKind::NoLineCompensation,
            ),
            (
                LinePreviewGains::default().into(),
                ControllerKind::LinePreview,
            ),
        ];
        for (g, kind) in kinds {
            let c = Controller::new(p, g, kind, 1e-3).unwrap();
            let mut st = c.initial_state(2e5).unwrap();
            for k in 0..50 {
                let inp = ControllerInput {
                    x: 1e-4 * k as f64,
                    p_v: 2e5 + 100.0 * k as f64,
                    p_a: 2e5,
                    x_d: 0.01,
                    dx_d: 0.0,
                    ddx_d: 0.0,
                };
                c.step(&mut st, &inp);
            }
            let b = c.checkpoint(&st).to_vec();
            assert_eq!(c.restore(&b).unwrap(), st);
            let mut accepted = 0;
            for bit in 0..b.len() * 8 {
                let mut f = b.clone();
                f[bit / 8] ^= 1 << (bit % 8);
                if c.restore(&f).is_ok() {
                    accepted += 1;
                }
            }
            assert_eq!(
                accepted,
                0,
                "{kind:?}: {accepted} flips of {} accepted",
                b.len() * 8
            );
            let mut f = b.clone();
            f[100] ^= 4;
            let e = c.restore(&f).unwrap_err();
            assert_eq!(e.field, "checkpoint");
            assert!(
                e.value
                    .contains("a checksum mismatch: the bytes are corrupted"),
                "{e}"
            );
        }
        let s = PlantState {
            t: 1.25,
            x: 0.01,
            v: -0.2,
            p_a: 2.5e5,
            p_l: 2.4e5,
        };
        let b = s.to_bytes();
        assert_eq!(PlantState::from_bytes(&b).unwrap(), s);
        for bit in 0..b.len() * 8 {
            let mut f = b;
            f[bit / 8] ^= 1 << (bit % 8);
            assert!(PlantState::from_bytes(&f).is_err(), "plant bit {bit}");
        }
        // the legacy plant format still loads (no checksum)
        let mut old = b[..PLANT_LEGACY_BYTES].to_vec();
        old[..8].copy_from_slice(b"PNEUPS01");
        assert_eq!(PlantState::from_bytes(&old).unwrap(), s);
    }
}
